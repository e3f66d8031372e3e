//! NumPy arrays in and out: a volume from an array of shape (Z, Y, X) read
//! in place where it is C-contiguous, aligned and in native byte order
//! (else copied once by `numpy.require`), and images and volumes out as
//! arrays that take over voxcast's buffers.

use std::any::Any;
use std::sync::Arc;

use numpy::{Element, PyArray1, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use voxcast::volume::{VoxelData, Voxels};
use voxcast::{Image, Volume, VoxelType};

use crate::errors::{bad_argument, OrRaise};

/// The volume of `object`, an array-like of shape (Z, Y, X) (x fastest, as
/// in the files) and dtype uint8, uint16, int8, int16 or float32, with
/// `spacing` along (x, y, z).
pub fn volume(object: &Bound<'_, PyAny>, spacing: [f32; 3]) -> PyResult<Volume> {
    let py = object.py();
    let numpy = py.import("numpy")?;
    let array = numpy.call_method1("asarray", (object,))?;
    let dtype = array.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    let itemsize: usize = dtype.getattr("itemsize")?.extract()?;
    let voxel_type = match (kind.as_str(), itemsize) {
        ("u", 1) => VoxelType::U8,
        ("u", 2) => VoxelType::U16,
        ("i", 1) => VoxelType::I8,
        ("i", 2) => VoxelType::I16,
        ("f", 4) => VoxelType::F32,
        _ => {
            return Err(bad_argument(format!(
                "a volume of dtype {dtype} is not one voxcast renders: uint8, uint16, int8, int16 or float32 (convert it with .astype)"
            )))
        }
    };
    let shape: Vec<usize> = array.getattr("shape")?.extract()?;
    let [z, y, x] = shape[..] else {
        return Err(bad_argument(format!(
            "a volume is a 3-D array of shape (Z, Y, X), not of shape {shape:?}"
        )));
    };
    let axis = |n: usize| {
        u32::try_from(n).map_err(|_| bad_argument(format!("volume shape {shape:?} is too large")))
    };
    let dims = [axis(x)?, axis(y)?, axis(z)?];
    // The array itself where it already is C-ordered, aligned and native;
    // else one copy that is.
    let native = dtype.call_method1("newbyteorder", ("=",))?;
    let options = PyDict::new(py);
    options.set_item("dtype", native)?;
    options.set_item("requirements", ["C", "A"])?;
    let array = numpy.call_method("require", (array,), Some(&options))?;
    let voxels = match voxel_type {
        VoxelType::U8 => Voxels::U8(in_place(&array)?),
        VoxelType::U16 => Voxels::U16(in_place(&array)?),
        VoxelType::I8 => Voxels::I8(in_place(&array)?),
        VoxelType::I16 => Voxels::I16(in_place(&array)?),
        VoxelType::F32 => Voxels::F32(in_place(&array)?),
    };
    Volume::new(dims, spacing, voxels).or_raise()
}

/// The voxels of a C-contiguous, aligned, native 3-D array, without a copy:
/// the array is kept alive (and should not be written) while voxcast holds them.
fn in_place<T: Element + Send + Sync + 'static>(
    array: &Bound<'_, PyAny>,
) -> PyResult<VoxelData<T>> {
    let array = array.cast::<PyArray3<T>>()?;
    debug_assert!(array.is_c_contiguous() && array.is_aligned());
    let (start, len) = (array.data() as *const T, array.len());
    let owner: Arc<dyn Any + Send + Sync> = Arc::new(array.clone().unbind());
    // SAFETY: the array is C-contiguous and aligned (numpy.require), so its
    // `len` elements start at `data()`; the owner keeps it, and so them, alive.
    Ok(unsafe { VoxelData::borrowed_from(start, len, owner) })
}

/// An image as an array of shape (H, W, 4), float32, top row first, taking
/// over the image's buffer.
pub fn image(py: Python<'_>, image: Image) -> PyResult<Bound<'_, PyAny>> {
    let (width, height) = (image.width as usize, image.height as usize);
    let flat = PyArray1::from_vec(py, image.pixels.into_flattened());
    Ok(flat.reshape([height, width, 4])?.into_any())
}

/// A volume's voxels as an array of shape (Z, Y, X) in their native dtype.
pub fn voxels(py: Python<'_>, volume: Volume) -> PyResult<Bound<'_, PyAny>> {
    let [x, y, z] = volume.dims().map(|d| d as usize);
    let shape = [z, y, x];
    Ok(match volume.into_voxels() {
        Voxels::U8(v) => PyArray1::from_vec(py, v.into_vec())
            .reshape(shape)?
            .into_any(),
        Voxels::U16(v) => PyArray1::from_vec(py, v.into_vec())
            .reshape(shape)?
            .into_any(),
        Voxels::I8(v) => PyArray1::from_vec(py, v.into_vec())
            .reshape(shape)?
            .into_any(),
        Voxels::I16(v) => PyArray1::from_vec(py, v.into_vec())
            .reshape(shape)?
            .into_any(),
        Voxels::F32(v) => PyArray1::from_vec(py, v.into_vec())
            .reshape(shape)?
            .into_any(),
    })
}

//! Raw volume files: voxels only, x fastest, with the layout given by the user.

use std::io::Read;
use std::path::Path;

use super::{checked_voxel_count, Volume, VoxelType, Voxels};
use crate::{Error, Result};

/// What a raw file holds, since the file itself does not say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawLayout {
    /// Voxels along x, y, z.
    pub dims: [u32; 3],
    /// The voxel type.
    pub voxel_type: VoxelType,
    /// World distance between voxel centres.
    pub spacing: [f32; 3],
    /// True for big-endian multi-byte voxels.
    pub big_endian: bool,
}

/// Reads a raw volume. The file must hold exactly the voxels the layout
/// describes; this is checked against the file's size before anything is
/// allocated, so a wrong `--dims` cannot trigger a huge allocation.
pub fn read_raw(path: &Path, layout: &RawLayout) -> Result<Volume> {
    let shown = path.display().to_string();
    let io = |source| Error::Io {
        path: shown.clone(),
        cause: source,
    };
    let count =
        checked_voxel_count(layout.dims).map_err(|e| Error::input(format!("{shown}: {e}")))?;
    let expected = count * layout.voxel_type.size() as u64;
    let file = std::fs::File::open(path).map_err(io)?;
    let metadata = file.metadata().map_err(io)?;
    if !metadata.is_file() {
        let what = if metadata.is_dir() {
            "a directory"
        } else {
            "not a regular file"
        };
        return Err(Error::input(format!(
            "{shown}: is {what}, not a volume file"
        )));
    }
    let actual = metadata.len();
    if actual != expected {
        let [x, y, z] = layout.dims;
        return Err(Error::input(format!(
            "{shown}: a {x}x{y}x{z} {} volume needs {expected} bytes, the file has {actual}",
            layout.voxel_type.name()
        )));
    }
    let mut bytes = Vec::new();
    bytes
        .try_reserve_exact(expected as usize)
        .map_err(|_| Error::OutOfMemory(format!("{shown}: {expected} bytes of voxels")))?;
    // One byte more than expected tells a file that grew meanwhile.
    file.take(expected + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 != expected {
        return Err(Error::input(format!(
            "{shown}: file changed size while being read"
        )));
    }
    let voxels = decode(&bytes, layout.voxel_type, layout.big_endian);
    Volume::new(layout.dims, layout.spacing, voxels)
        .map_err(|e| Error::input(format!("{shown}: {e}")))
}

/// Decodes packed voxels of one type and byte order: one copy, the bytes
/// swapped in place where the order is not the host's.
pub(crate) fn decode(bytes: &[u8], voxel_type: VoxelType, big_endian: bool) -> Voxels {
    fn copied<V: bytemuck::Pod>(bytes: &[u8], big_endian: bool) -> Vec<V> {
        let mut voxels: Vec<V> = bytemuck::pod_collect_to_vec(bytes);
        to_host_order(&mut voxels, big_endian);
        voxels
    }
    match voxel_type {
        VoxelType::U8 => Voxels::U8(bytes.to_vec().into()),
        VoxelType::U16 => Voxels::U16(copied(bytes, big_endian).into()),
        VoxelType::I8 => Voxels::I8(bytes.iter().map(|&b| b as i8).collect()),
        VoxelType::I16 => Voxels::I16(copied(bytes, big_endian).into()),
        VoxelType::F32 => Voxels::F32(copied(bytes, big_endian).into()),
    }
}

/// Reverses the bytes of each of `voxels`, read in the file's order
/// (`big_endian`), where that is not the host's.
pub(crate) fn to_host_order<V: bytemuck::Pod>(voxels: &mut [V], big_endian: bool) {
    let size = std::mem::size_of::<V>();
    if big_endian != cfg!(target_endian = "big") && size > 1 {
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(voxels);
        bytes.chunks_exact_mut(size).for_each(<[u8]>::reverse);
    }
}

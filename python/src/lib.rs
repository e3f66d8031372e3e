//! voxcast for Python: NumPy volumes in, NumPy images out, rendered by the
//! same library the command line uses (`voxcast._voxcast`; the package
//! `voxcast` re-exports it and python/voxcast/__init__.pyi types it).

mod arrays;
mod errors;
mod keywords;
mod prepared;
mod renderer;
mod scene;

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyDict;
use voxcast::volume::{marschner_lobb_as, read_volume, RawLayout};
use voxcast::VoxelType;

use errors::OrRaise;
use keywords::Keywords;
use renderer::Renderer;
use voxcast::cpu::Backend;

/// `value` (any serde type: a report, a device) as Python dicts and lists.
fn to_dict(py: Python<'_>, value: &impl serde::Serialize) -> PyResult<Py<PyAny>> {
    let value = serde_json::to_value(value)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(pythonize::pythonize(py, &value)?.unbind())
}

/// The module-level functions' renderer, opened on first use.
fn default_renderer(py: Python<'_>) -> PyResult<&'static Py<Renderer>> {
    static DEFAULT: PyOnceLock<Py<Renderer>> = PyOnceLock::new();
    DEFAULT.get_or_try_init(py, || Py::new(py, Renderer::open(None, None)?))
}

/// The Vulkan devices, each a dict (name, type, driver, API version,
/// limits), `chosen` True on the one a Renderer() opens.
#[pyfunction]
fn devices(py: Python<'_>) -> PyResult<Py<PyAny>> {
    let devices = voxcast::gpu::list_devices().or_raise()?;
    let chosen = voxcast::gpu::automatic_choice(&devices);
    let listed: Vec<serde_json::Value> = devices
        .iter()
        .map(|d| {
            let mut entry = serde_json::to_value(d).unwrap_or_default();
            entry["chosen"] = serde_json::Value::Bool(Some(d.index) == chosen);
            entry
        })
        .collect();
    to_dict(py, &listed)
}

/// Renders `scene` where `keywords` say: on the CPU reference, or on the
/// default Renderer's device.
fn render_by_default<'py>(
    py: Python<'py>,
    scene: &voxcast::Scene,
    keywords: &Keywords,
) -> PyResult<Bound<'py, PyAny>> {
    let image = match keywords.backend.unwrap_or_default() {
        Backend::Gpu => default_renderer(py)?
            .get()
            .render_scene_of(py, scene, keywords)?,
        cpu => renderer::render_on_cpu(py, scene, cpu)?,
    };
    arrays::image(py, image)
}

/// Renders `volume`, an array of shape (Z, Y, X) (x fastest) and dtype
/// uint8, uint16, int8, int16 or float32, with the default Renderer (with
/// backend="cpu" or "cpu-f64", on the CPU reference, opening no device).
/// Returns an (H, W, 4) float32 array, top row first: the colour over the
/// background (premultiplied with the default black one) and the opacity.
///
/// The keywords are the scene file's keys; unset ones keep its defaults:
/// spacing (x, y, z) = (1, 1, 1); window (lo, hi) = the data's range;
/// tf = "ramp" (a preset, "x:r,g,b,a;..." points, a ParaView preset file,
/// or an (M, 5) array of x, r, g, b, a); gradient_opacity = None
/// ((magnitude, factor) points); size (width, height) = (512, 512);
/// camera = a dict of [camera] keys (projection, azimuth, elevation,
/// distance, eye, target, up, fov, view_height, background); oversample
/// = 5 (or "auto:E": N per brick for the error target E); correction = "polyfit"; termination = 0.99; lighting = False (True
/// or a dict of ambient, diffuse, specular, shininess); jitter = None (True
/// or a seed); skip_empty = True; interpolation = "exact"; blend =
/// "composite"; crop = (x0, x1, y0, y1, z0, z1); clip = [(nx, ny, nz, d),
/// ...]; memory_budget = None (bytes or "256MiB": bricks); backend = "gpu".
///
/// Raises ValueError for bad arguments and voxels, RuntimeError for the
/// device (no Vulkan driver or device, validation errors).
#[pyfunction]
#[pyo3(signature = (volume, **kwargs))]
fn render<'py>(
    volume: &Bound<'py, PyAny>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let py = volume.py();
    let keywords = Keywords::read(kwargs)?;
    let scene = scene::of_array(volume, &keywords)?;
    render_by_default(py, &scene, &keywords)
}

/// Renders a TOML scene file (None: the built-in scene), `kwargs` over its keys.
#[pyfunction]
#[pyo3(signature = (path=None, **kwargs))]
fn render_scene<'py>(
    py: Python<'py>,
    path: Option<&Bound<'py, PyAny>>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let keywords = Keywords::read(kwargs)?;
    let scene = scene::of_file(py, path, &keywords)?;
    render_by_default(py, &scene, &keywords)
}

/// Reads a NRRD file, or a raw one given its dims (x, y, z) and type:
/// (voxels of shape (Z, Y, X) in their native dtype, spacing (x, y, z)).
#[pyfunction]
#[pyo3(signature = (path, *, dims=None, r#type=None, spacing=None, big_endian=false))]
fn load_volume<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    dims: Option<[u32; 3]>,
    r#type: Option<String>,
    spacing: Option<[f32; 3]>,
    big_endian: bool,
) -> PyResult<(Bound<'py, PyAny>, (f32, f32, f32))> {
    let layout =
        match (dims, r#type) {
            (None, None) if spacing.is_none() => None,
            (Some(dims), Some(voxel_type)) => Some(RawLayout {
                dims,
                voxel_type: voxel_type.parse::<VoxelType>().or_raise()?,
                spacing: spacing.unwrap_or([1.0; 3]),
                big_endian,
            }),
            _ => return Err(errors::bad_argument(
                "a raw volume needs both dims=(x, y, z) and type=; a NRRD file describes itself",
            )),
        };
    let volume = py
        .detach(|| read_volume(&path, layout.as_ref()))
        .or_raise()?;
    let [sx, sy, sz] = volume.spacing();
    Ok((arrays::voxels(py, volume)?, (sx, sy, sz)))
}

/// The built-in volume: the Marschner-Lobb signal on side^3 voxels of
/// `dtype`, shape (Z, Y, X); with tf="rings" and window=(0, 1) (in the
/// dtype's units for integer types) it is the built-in scene.
#[pyfunction]
#[pyo3(signature = (side=None, dtype="float32"))]
fn marschner_lobb<'py>(
    py: Python<'py>,
    side: Option<u32>,
    dtype: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let side = side.unwrap_or(voxcast::scene::DEFAULT_VOLUME_SIDE);
    let voxel_type = dtype.parse::<VoxelType>().or_raise()?;
    let volume = py
        .detach(|| marschner_lobb_as(side, voxel_type))
        .or_raise()?;
    arrays::voxels(py, volume)
}

/// The fit error of the fast corrections over the segments the rays
/// traverse: the report of `voxcast fit-error --json`, as a dict.
#[pyfunction]
#[pyo3(signature = (volume, **kwargs))]
fn fit_error<'py>(
    volume: &Bound<'py, PyAny>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Py<PyAny>> {
    let py = volume.py();
    let keywords = Keywords::read(kwargs)?;
    let scene = scene::of_array(volume, &keywords)?;
    let report = py
        .detach(|| voxcast::report::fit_error(&scene))
        .or_raise()?;
    to_dict(py, &report)
}

/// Renders `volume` on the default Renderer's device and on the CPU
/// reference: the report of `voxcast compare --json`, as a dict.
#[pyfunction]
#[pyo3(signature = (volume, *, max_tolerance=None, mean_tolerance=None, **kwargs))]
fn compare<'py>(
    volume: &Bound<'py, PyAny>,
    max_tolerance: Option<f64>,
    mean_tolerance: Option<f64>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Py<PyAny>> {
    let py = volume.py();
    let keywords = Keywords::read(kwargs)?;
    let scene = scene::of_array(volume, &keywords)?;
    let tolerance = scene::tolerance(max_tolerance, mean_tolerance);
    default_renderer(py)?
        .get()
        .compare_scene(py, &scene, tolerance)
}

/// The extension module.
#[pymodule]
fn _voxcast(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Renderer>()?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(render_scene, m)?)?;
    m.add_function(wrap_pyfunction!(load_volume, m)?)?;
    m.add_function(wrap_pyfunction!(marschner_lobb, m)?)?;
    m.add_function(wrap_pyfunction!(fit_error, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    // An attribute, not in __all__ (`from voxcast import *` takes the API only).
    m.setattr("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

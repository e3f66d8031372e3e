//! `voxcast.Renderer`: a device, and the scenes prepared on it
//! (src/prepared.rs). Every render on one `Renderer` takes its lock, so two
//! threads rendering with it take turns.

use std::sync::Mutex;

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use voxcast::cpu::Backend;
use voxcast::gpu::bricked::{needs_bricks, BrickedScene};
use voxcast::gpu::{DeviceSelector, Gpu, GpuOptions, Validation};
use voxcast::report::{self, Tolerance};
use voxcast::{cpu, Image, Scene};

use crate::errors::{bad_argument, to_python, OrRaise};
use crate::keywords::Keywords;
use crate::prepared::PreparedScenes;
use crate::{arrays, scene};

/// A Vulkan device that keeps its compiled modules and prepared scenes
/// between renders.
#[pyclass(module = "voxcast", frozen)]
pub struct Renderer {
    gpu: Gpu,
    /// Held by every render: one at a time.
    prepared: Mutex<PreparedScenes>,
}

impl Renderer {
    /// Opens the device `device` picks (None: the automatic choice) with
    /// the validation layer per `validation` (None: VOXCAST_VALIDATION).
    pub fn open(device: Option<&Bound<'_, PyAny>>, validation: Option<bool>) -> PyResult<Self> {
        let mut options = GpuOptions::from_env();
        options.device = match device {
            None => None,
            Some(d) if d.is_none() => None,
            Some(d) => Some(match d.extract::<usize>() {
                Ok(index) => DeviceSelector::Index(index),
                Err(_) => DeviceSelector::Name(d.extract::<String>().map_err(|_| {
                    bad_argument("device is an index from voxcast.devices() or part of a name")
                })?),
            }),
        };
        match validation {
            None => {}
            Some(true) => options.validation = Validation::Required,
            Some(false) => options.validation = Validation::Off,
        }
        let gpu = Gpu::new(&options).or_raise()?;
        Ok(Renderer {
            gpu,
            prepared: Mutex::new(PreparedScenes::default()),
        })
    }

    /// Renders `scene` as `keywords` say where: on the CPU, or on this
    /// device (in bricks under a memory budget, or where the volume needs
    /// them), the GIL released.
    pub fn render_scene_of(
        &self,
        py: Python<'_>,
        scene: &Scene,
        keywords: &Keywords,
    ) -> PyResult<Image> {
        let backend = keywords.backend.unwrap_or_default();
        if backend != Backend::Gpu {
            return render_on_cpu(py, scene, backend);
        }
        let budget = scene::memory_budget(keywords)?;
        let image = py.detach(|| self.frame(scene, budget)).map_err(to_python)?;
        self.check_validation()?;
        Ok(image)
    }

    /// One frame of `scene` on the device.
    fn frame(&self, scene: &Scene, budget: Option<u64>) -> voxcast::Result<Image> {
        let mut prepared = self.prepared.lock().unwrap_or_else(|e| e.into_inner());
        let settings = scene.settings();
        let gpu = &self.gpu;
        if budget.is_some() || needs_bricks(gpu, &settings, &scene.volume, None)? {
            let bricked = BrickedScene::new(gpu, &settings, &scene.volume, budget)?;
            return Ok(bricked.frame(gpu, &scene.volume)?.image);
        }
        prepared.frame(gpu, scene)
    }

    /// A RuntimeError where the validation layer reported errors.
    fn check_validation(&self) -> PyResult<()> {
        let errors = self.gpu.take_validation_errors();
        match errors.first() {
            None => Ok(()),
            Some(first) => Err(PyRuntimeError::new_err(format!(
                "{} Vulkan validation error(s), first: {first}",
                errors.len()
            ))),
        }
    }

    /// `compare` on this device.
    pub fn compare_scene(
        &self,
        py: Python<'_>,
        scene: &Scene,
        tolerance: Tolerance,
    ) -> PyResult<Py<PyAny>> {
        let comparison = py.detach(|| {
            let _turn = self.prepared.lock().unwrap_or_else(|e| e.into_inner());
            report::compare(&self.gpu, scene, tolerance)
        });
        let comparison = comparison.map_err(to_python)?;
        self.check_validation()?;
        crate::to_dict(py, &comparison)
    }
}

#[pymethods]
impl Renderer {
    #[new]
    #[pyo3(signature = (device=None, validation=None))]
    fn new(device: Option<&Bound<'_, PyAny>>, validation: Option<bool>) -> PyResult<Self> {
        Renderer::open(device, validation)
    }

    /// The device: name, type, driver, API version, limits.
    #[getter]
    fn device(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        crate::to_dict(py, self.gpu.info())
    }

    /// How many scenes this renderer has prepared (uploaded and compiled);
    /// a render that reuses a kept one adds none.
    #[getter]
    fn scenes_prepared(&self, py: Python<'_>) -> u64 {
        // Waits for a render in progress without the GIL, as renders do.
        py.detach(|| {
            let prepared = self.prepared.lock().unwrap_or_else(|e| e.into_inner());
            prepared.prepared()
        })
    }

    /// Whether the Vulkan validation layer checks this device's work.
    #[getter]
    fn validation(&self) -> bool {
        self.gpu.validation_enabled()
    }

    /// Renders `volume` (Z, Y, X) to an (H, W, 4) float32 array; see
    /// `voxcast.render`.
    #[pyo3(signature = (volume, **kwargs))]
    fn render<'py>(
        &self,
        volume: &Bound<'py, PyAny>,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let py = volume.py();
        let keywords = Keywords::read(kwargs)?;
        let scene = scene::of_array(volume, &keywords)?;
        let image = self.render_scene_of(py, &scene, &keywords)?;
        arrays::image(py, image)
    }

    /// Renders the TOML scene at `path` (None: the built-in scene) with
    /// `kwargs` over its keys; see `voxcast.render_scene`.
    #[pyo3(signature = (path=None, **kwargs))]
    fn render_scene<'py>(
        &self,
        py: Python<'py>,
        path: Option<&Bound<'py, PyAny>>,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let keywords = Keywords::read(kwargs)?;
        let scene = scene::of_file(py, path, &keywords)?;
        let image = self.render_scene_of(py, &scene, &keywords)?;
        arrays::image(py, image)
    }

    /// Renders `volume` on this device and on the CPU reference and
    /// compares them; see `voxcast.compare`.
    #[pyo3(signature = (volume, *, max_tolerance=None, mean_tolerance=None, **kwargs))]
    fn compare<'py>(
        &self,
        volume: &Bound<'py, PyAny>,
        max_tolerance: Option<f64>,
        mean_tolerance: Option<f64>,
        kwargs: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Py<PyAny>> {
        let keywords = Keywords::read(kwargs)?;
        let scene = scene::of_array(volume, &keywords)?;
        let tolerance = scene::tolerance(max_tolerance, mean_tolerance);
        self.compare_scene(volume.py(), &scene, tolerance)
    }

    fn __repr__(&self) -> String {
        let info = self.gpu.info();
        format!(
            "Renderer(device={:?}, driver={:?}, validation={})",
            info.name,
            format!("{} {}", info.driver_name, info.driver_info),
            self.gpu.validation_enabled()
        )
    }
}

/// Renders `scene` on the CPU reference (`backend` cpu: f32, cpu-f64: f64),
/// the GIL released. The whole volume at once: a memory budget is the
/// device's, and the bricked image is the whole one.
pub fn render_on_cpu(py: Python<'_>, scene: &Scene, backend: Backend) -> PyResult<Image> {
    py.detach(|| match backend {
        Backend::CpuF64 => cpu::render::<f64>(scene),
        _ => cpu::render::<f32>(scene),
    })
    .map(|frame| frame.image)
    .map_err(to_python)
}

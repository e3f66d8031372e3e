//! The keywords of `render`, `render_scene`, `compare` and `fit_error`:
//! the scene file's keys (src/scene_file.rs) under their own names, read
//! into a `SceneFile` so that Python and the command line build scenes the
//! same way.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use serde::Deserialize;
use voxcast::cpu::Backend;
use voxcast::scene_file::{
    CameraSection, ClipSection, LightingSection, MemoryBudget, Oversample, SamplingSection,
    SceneFile, TransferSection, VolumeSection,
};

use crate::errors::bad_argument;

/// `tf=`: a preset name, a points string, a ParaView preset file, or rows
/// of (x, r, g, b, a).
#[derive(Debug, Clone, Deserialize)]
#[serde(
    untagged,
    expecting = "a preset name, a points string, a ParaView preset path, or (M, 5) rows of x, r, g, b, a"
)]
pub enum Transfer {
    /// A preset, `x:r,g,b,a;...` points, or a ParaView file's path.
    Text(String),
    /// Control points (x across the window in [0, 1]; r, g, b; opacity per
    /// voxel length).
    Points(Vec<[f32; 5]>),
}

/// `lighting=`: on with the defaults, off, or on with some coefficients.
#[derive(Debug, Clone, Deserialize)]
#[serde(
    untagged,
    expecting = "True, False, or a dict of ambient, diffuse, specular, shininess"
)]
pub enum Lighting {
    /// True: on with the default coefficients; False: off.
    On(bool),
    /// On, with these of `ambient`, `diffuse`, `specular`, `shininess`.
    With(LightingSection),
}

/// `jitter=`: off, on with seed 0, or on with a seed.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(untagged, expecting = "True, False, or a seed (an integer from 0)")]
pub enum Jitter {
    /// On (seed 0) or off.
    On(bool),
    /// On, with this seed.
    Seed(u32),
}

/// Every keyword; unset ones keep the scene file's defaults.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Keywords {
    /// World distance between voxel centres along (x, y, z) (arrays only).
    pub spacing: Option<[f32; 3]>,
    /// Raw values at the transfer function's ends.
    pub window: Option<[f64; 2]>,
    /// The transfer function.
    pub tf: Option<Transfer>,
    /// Gradient-magnitude opacity: (magnitude, factor) points.
    pub gradient_opacity: Option<Vec<[f32; 2]>>,
    /// Image (width, height).
    pub size: Option<[u32; 2]>,
    /// The scene file's `[camera]` keys.
    pub camera: Option<CameraSection>,
    /// N, samples per voxel length, or `"auto:E"`.
    pub oversample: Option<Oversample>,
    /// The opacity correction.
    pub correction: Option<String>,
    /// Early-termination opacity (above 1: never).
    pub termination: Option<f32>,
    /// Blinn-Phong shading.
    pub lighting: Option<Lighting>,
    /// Seeded jitter of the ray starts.
    pub jitter: Option<Jitter>,
    /// Empty-space skipping.
    pub skip_empty: Option<bool>,
    /// "exact" or "hardware".
    pub interpolation: Option<String>,
    /// "composite", "maximum", "minimum" or "average".
    pub blend: Option<String>,
    /// The voxels kept, (x0, x1, y0, y1, z0, z1), inclusive.
    pub crop: Option<[f32; 6]>,
    /// Clipping planes (nx, ny, nz, d), each keeping n.x + d >= 0.
    pub clip: Option<Vec<[f32; 4]>>,
    /// Device bytes (or "256MiB"): the volume renders in bricks that fit.
    pub memory_budget: Option<MemoryBudget>,
    /// "gpu", "cpu" or "cpu-f64".
    pub backend: Option<Backend>,
}

impl Keywords {
    /// Reads `**kwargs` (None: none given). NumPy arrays and scalars and
    /// path-like objects are taken as the lists, numbers and strings they hold.
    pub fn read(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Keywords> {
        let Some(kwargs) = kwargs else {
            return Ok(Keywords::default());
        };
        let plain = plain(kwargs.as_any())?;
        let mut keywords = pythonize::Depythonizer::from_object(&plain);
        serde_path_to_error::deserialize(&mut keywords).map_err(|e| {
            let keyword = e.path().to_string();
            match keyword.as_str() {
                "." => bad_argument(format!("bad keyword: {}", e.inner())),
                _ => bad_argument(format!("bad keyword {keyword}: {}", e.inner())),
            }
        })
    }

    /// The scene these keywords describe, as a scene file would.
    pub fn scene_file(&self) -> SceneFile {
        let mut camera = self.camera.clone().unwrap_or_default();
        if self.size.is_some() {
            camera.size = self.size;
        }
        let (jitter, jitter_seed) = match self.jitter {
            None => (None, None),
            Some(Jitter::On(on)) => (Some(on), None),
            Some(Jitter::Seed(seed)) => (Some(true), Some(seed)),
        };
        SceneFile {
            volume: VolumeSection {
                window: self.window,
                crop: self.crop,
                memory_budget: self.memory_budget.clone(),
                ..Default::default()
            },
            transfer: TransferSection {
                gradient_opacity: self.gradient_opacity.clone(),
                ..self.tf.as_ref().map(transfer).unwrap_or_default()
            },
            camera,
            sampling: SamplingSection {
                oversample: self.oversample,
                correction: self.correction.clone(),
                termination: self.termination,
                jitter,
                jitter_seed,
                skip_empty: self.skip_empty,
                interpolation: self.interpolation.clone(),
                blend: self.blend.clone(),
                depth_threshold: None,
            },
            lighting: match &self.lighting {
                None => None,
                Some(Lighting::On(on)) => Some(LightingSection {
                    enabled: Some(*on),
                    ..Default::default()
                }),
                Some(Lighting::With(section)) => Some(section.clone()),
            },
            clip: self
                .clip
                .iter()
                .flatten()
                .map(|&plane| ClipSection { plane })
                .collect(),
        }
    }
}

/// The `[transfer]` section of `tf=`. A string with a colon is points, one
/// naming a file or ending in .json a ParaView preset, any other a preset
/// name (the library names the presets where it knows none such).
fn transfer(tf: &Transfer) -> TransferSection {
    match tf {
        Transfer::Points(rows) => TransferSection {
            // f32's Display round-trips, so the points are exactly the rows.
            points: Some(
                rows.iter()
                    .map(|[x, r, g, b, a]| format!("{x}:{r},{g},{b},{a}"))
                    .collect::<Vec<_>>()
                    .join(";"),
            ),
            ..Default::default()
        },
        Transfer::Text(text) => {
            let path = std::path::Path::new(text);
            if path.is_file() || text.ends_with(".json") {
                TransferSection {
                    paraview: Some(path.to_path_buf()),
                    ..Default::default()
                }
            } else if text.contains(':') {
                TransferSection {
                    points: Some(text.clone()),
                    ..Default::default()
                }
            } else {
                TransferSection {
                    preset: Some(text.clone()),
                    ..Default::default()
                }
            }
        }
    }
}

/// `object` with NumPy arrays and scalars as Python lists and numbers
/// (`tolist`), path-like objects as strings, inside dicts, lists and tuples.
fn plain<'py>(object: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let py = object.py();
    if let Ok(dict) = object.cast::<PyDict>() {
        let copy = PyDict::new(py);
        for (key, value) in dict.iter() {
            copy.set_item(key, plain(&value)?)?;
        }
        return Ok(copy.into_any());
    }
    if object.is_instance_of::<PyList>() || object.is_instance_of::<PyTuple>() {
        let items = object
            .try_iter()?
            .map(|item| plain(&item?))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(PyList::new(py, items)?.into_any());
    }
    let numpy = py.import("numpy")?;
    if object.is_instance(&numpy.getattr("ndarray")?)?
        || object.is_instance(&numpy.getattr("generic")?)?
    {
        return object.call_method0("tolist");
    }
    if object.hasattr("__fspath__")? {
        return py.import("os")?.call_method1("fspath", (object,));
    }
    Ok(object.clone())
}

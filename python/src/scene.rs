//! Scenes from Python's arguments: an array and keywords, or a scene file
//! and keywords over its keys, built by the library's `SceneFile`.

use std::path::PathBuf;

use pyo3::prelude::*;
use voxcast::report::Tolerance;
use voxcast::scene_file::{Defaults, SceneFile};
use voxcast::Scene;

use crate::arrays;
use crate::errors::{bad_argument, OrRaise};
use crate::keywords::Keywords;

/// The scene of `volume`, an array, as `keywords` describe it.
pub fn of_array(volume: &Bound<'_, PyAny>, keywords: &Keywords) -> PyResult<Scene> {
    let spacing = keywords.spacing.unwrap_or([1.0; 3]);
    let volume = arrays::volume(volume, spacing)?;
    keywords
        .scene_file()
        .build_around(volume, Defaults::RENDER)
        .or_raise()
}

/// The scene of the file at `path` (None: the built-in scene) with
/// `keywords` over its keys, as the command line's flags go over a file's.
pub fn of_file(
    py: Python<'_>,
    path: Option<&Bound<'_, PyAny>>,
    keywords: &Keywords,
) -> PyResult<Scene> {
    if keywords.spacing.is_some() {
        return Err(bad_argument(
            "spacing is for arrays: a scene file gives its volume's ([volume] spacing for raw files)",
        ));
    }
    let file = match path.filter(|p| !p.is_none()) {
        None => SceneFile::default(),
        Some(path) => {
            let path: PathBuf = path.extract()?;
            SceneFile::read(&path).or_raise()?
        }
    };
    let file = file.overlay(keywords.scene_file());
    py.detach(|| file.build(Defaults::RENDER)).or_raise()
}

/// The memory budget the keywords give, in bytes.
pub fn memory_budget(keywords: &Keywords) -> PyResult<Option<u64>> {
    keywords
        .memory_budget
        .as_ref()
        .map(|b| b.bytes())
        .transpose()
        .or_raise()
}

/// `compare`'s bounds: the command line's defaults where not given.
pub fn tolerance(max_tolerance: Option<f64>, mean_tolerance: Option<f64>) -> Tolerance {
    Tolerance {
        max_tolerance: max_tolerance.unwrap_or(Tolerance::DEFAULT.max_tolerance),
        mean_tolerance: mean_tolerance.unwrap_or(Tolerance::DEFAULT.mean_tolerance),
    }
}

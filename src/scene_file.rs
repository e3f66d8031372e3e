//! Scene files (TOML): a scene described by what a user would write, every
//! key optional. A `SceneFile` is also what command-line flags build, so that
//! flags can override a file key by key (`SceneFile::overlay`) before
//! `SceneFile::build` turns the result into a validated [`Scene`].
//!
//! ```toml
//! [volume]
//! path = "../../shared/data/engine.nrrd"   # relative to this file
//! window = [60, 255]                        # raw values at the TF's ends (default: data range)
//!
//! [transfer]                                # one of: preset, points, colors + opacities, paraview
//! colors = [[0.0, 0.2, 0.3, 0.9], [1.0, 1.0, 0.9, 0.8]]   # x, r, g, b (x across the window, 0..1)
//! opacities = [[0.0, 0.0], [0.4, 0.0], [1.0, 0.6]]       # x, opacity per voxel length
//! gradient_opacity = [[0, 0], [40, 1]]      # opacity factor by gradient magnitude (raw / world unit)
//!
//! [camera]
//! azimuth = 30
//! elevation = 20
//! size = [512, 512]
//!
//! [sampling]
//! oversample = 5
//! correction = "polyfit"
//!
//! [lighting]                                # present: Blinn-Phong on (enabled = false turns it off)
//! specular = 0.4
//! ```

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::Deserialize;

use crate::camera::{Camera, Projection};
use crate::correction::Correction;
use crate::gradient_opacity::GradientOpacity;
use crate::paraview;
use crate::scene::{
    Blend, Cutaway, Interpolation, Lighting, Sampling, Scene, Settings, DEFAULT_AZIMUTH,
    DEFAULT_ELEVATION, DEFAULT_IMAGE_SIZE, DEFAULT_VOLUME_SIDE, MAX_CLIP_PLANES,
};
use crate::transfer::TransferFunction;
use crate::volume::{
    read_volume, Grid, MarschnerLobb, RawLayout, Volume, VolumeFile, VolumeSource, VoxelType,
};
use crate::{Error, Result};

/// The largest scene file voxcast reads (scene files are a few hundred bytes).
pub const MAX_SCENE_FILE_BYTES: u64 = 1 << 20;

/// A scene as written in a file or on the command line; every key optional.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// The volume and its value window.
    #[serde(default)]
    pub volume: VolumeSection,
    /// Colour and opacity per value.
    #[serde(default)]
    pub transfer: TransferSection,
    /// Camera and film.
    #[serde(default)]
    pub camera: CameraSection,
    /// N, correction, termination, jitter.
    #[serde(default)]
    pub sampling: SamplingSection,
    /// Shading (off unless the section is present).
    pub lighting: Option<LightingSection>,
    /// `[[clip]]`: clipping planes, at most 6, each `plane = [nx, ny, nz,
    /// d]` in world units (the volume centred on the origin), keeping the
    /// side where n.x + d >= 0.
    #[serde(default)]
    pub clip: Vec<ClipSection>,
}

/// One `[[clip]]` plane.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipSection {
    /// (nx, ny, nz, d): the plane keeps n.x + d >= 0.
    pub plane: [f32; 4],
}

/// `[volume]`: a file (NRRD, or raw with its layout) or the built-in signal.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VolumeSection {
    /// Volume file: NRRD is recognised from the file; anything else is raw and
    /// needs `dims` and `type`. Relative to the scene file. None: the built-in
    /// Marschner-Lobb signal.
    pub path: Option<PathBuf>,
    /// Raw files: voxels along x, y, z.
    pub dims: Option<[u32; 3]>,
    /// Raw files: uint8, uint16, int8, int16 or float32; the built-in signal:
    /// the type its values are converted to (default float32).
    #[serde(rename = "type")]
    pub voxel_type: Option<String>,
    /// Raw files: world distance between voxel centres (default 1, 1, 1).
    pub spacing: Option<[f32; 3]>,
    /// Raw files: multi-byte voxels are big-endian.
    pub big_endian: Option<bool>,
    /// Side of the built-in Marschner-Lobb volume.
    pub marschner_lobb_size: Option<u32>,
    /// Raw values at the transfer function's ends (default: the data's range;
    /// the built-in signal: [0, 1] in its type's units).
    pub window: Option<[f64; 2]>,
    /// Device memory per process, bytes or a size with units ("256MiB"):
    /// the volume renders in bricks that fit it, read from its file a brick
    /// at a time (src/partition.rs).
    pub memory_budget: Option<MemoryBudget>,
    /// The voxels kept, `[x0, x1, y0, y1, z0, z1]` (first and last per
    /// axis, inclusive, voxel coordinates): the rest drops out of the render
    /// (`crate::scene::Cutaway`).
    pub crop: Option<[f32; 6]>,
}

/// `memory_budget`: a number of bytes, or a size with units.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum MemoryBudget {
    /// Bytes.
    Bytes(u64),
    /// "256MiB", "1 GiB", "4096".
    Size(String),
}

impl MemoryBudget {
    /// Bytes.
    pub fn bytes(&self) -> Result<u64> {
        match self {
            MemoryBudget::Bytes(b) => Ok(*b),
            MemoryBudget::Size(text) => crate::partition::parse_budget(text),
        }
    }
}

/// `[transfer]`: exactly one way of giving the transfer function.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferSection {
    /// A named preset: rings or ramp.
    pub preset: Option<String>,
    /// `x:r,g,b,a;...` as on the command line.
    pub points: Option<String>,
    /// Colour points `[x, r, g, b]`, x in [0, 1] across the window (with `opacities`).
    pub colors: Option<Vec<[f32; 4]>>,
    /// Opacity points `[x, a]`, opacity per voxel length (with `colors`).
    pub opacities: Option<Vec<[f32; 2]>>,
    /// A ParaView colour-map preset (JSON with `RGBPoints`, optionally
    /// `Points`), relative to the scene file; its range is stretched over the
    /// window, as ParaView applies presets to the data range.
    pub paraview: Option<PathBuf>,
    /// Which preset of a ParaView file holding several (by `Name`).
    pub paraview_name: Option<String>,
    /// Gradient-magnitude opacity: points `[magnitude, factor]`, the
    /// magnitude in raw values per world unit, the factor in [0, 1]
    /// (`crate::gradient_opacity`); with any of the ways above.
    pub gradient_opacity: Option<Vec<[f32; 2]>>,
}

/// `[camera]`: an orbit (azimuth, elevation, distance) or eye / target / up.
/// World space has the volume's centre at the origin and z up.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// "perspective" (default) or "orthographic".
    pub projection: Option<String>,
    /// Degrees around the z axis (orbit).
    pub azimuth: Option<f32>,
    /// Degrees above the x-y plane (orbit).
    pub elevation: Option<f32>,
    /// Distance from the volume's centre (orbit; default: frames the volume).
    pub distance: Option<f32>,
    /// The eye (instead of an orbit).
    pub eye: Option<[f32; 3]>,
    /// The point looked at (default: the volume's centre).
    pub target: Option<[f32; 3]>,
    /// Roughly up on screen (default: z).
    pub up: Option<[f32; 3]>,
    /// Vertical field of view, degrees (perspective).
    pub fov: Option<f32>,
    /// Height of the view in world units (orthographic).
    pub view_height: Option<f32>,
    /// Image width and height in pixels.
    pub size: Option<[u32; 2]>,
    /// Background colour, RGB in [0, 1].
    pub background: Option<[f32; 3]>,
}

/// `[sampling] oversample` and `--oversample`: N samples per voxel length,
/// or `auto:E`, adaptive sampling for the error target E (`crate::adaptive`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Oversample {
    /// N everywhere.
    Fixed(u32),
    /// N per brick, for this error target.
    Auto(f32),
}

impl std::str::FromStr for Oversample {
    type Err = String;

    fn from_str(text: &str) -> std::result::Result<Self, String> {
        if let Some(error) = text.strip_prefix("auto:") {
            return error.parse().map(Oversample::Auto).map_err(|_| {
                format!(
                    "'{text}': auto:E takes an error target, a number in (0, 1) such as auto:0.002"
                )
            });
        }
        text.parse().map(Oversample::Fixed).map_err(|_| {
            format!("'{text}' is neither N, a whole number of samples per voxel length, nor auto:E")
        })
    }
}

impl<'de> Deserialize<'de> for Oversample {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Oversample;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("N, a whole number of samples per voxel length, or \"auto:E\"")
            }
            fn visit_u64<E: serde::de::Error>(self, n: u64) -> std::result::Result<Oversample, E> {
                let n = u32::try_from(n)
                    .map_err(|_| E::custom(format!("oversampling {n} is too large")))?;
                Ok(Oversample::Fixed(n))
            }
            fn visit_i64<E: serde::de::Error>(self, n: i64) -> std::result::Result<Oversample, E> {
                match u64::try_from(n) {
                    Ok(n) => self.visit_u64(n),
                    Err(_) => Err(E::custom(format!("oversampling {n} is outside 1..="))),
                }
            }
            fn visit_str<E: serde::de::Error>(
                self,
                text: &str,
            ) -> std::result::Result<Oversample, E> {
                text.parse().map_err(E::custom)
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// `[sampling]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SamplingSection {
    /// N: samples per voxel length, or `"auto:E"`.
    pub oversample: Option<Oversample>,
    /// The opacity correction by name (none, pow, table, polyfit, exact,
    /// polyfit-refined, pow-target).
    pub correction: Option<String>,
    /// Early-termination opacity (above 1: never).
    pub termination: Option<f32>,
    /// Seeded per-pixel jitter of the ray start.
    pub jitter: Option<bool>,
    /// The jitter's seed (default 0).
    pub jitter_seed: Option<u32>,
    /// Empty-space skipping (default on; false for comparisons: the same
    /// image, more samples).
    pub skip_empty: Option<bool>,
    /// exact (default) or hardware: the device's trilinear filter.
    pub interpolation: Option<String>,
    /// composite (default), maximum, minimum or average (`crate::scene::Blend`).
    pub blend: Option<String>,
    /// The opacity at which `--out-depth` takes a ray's depth (default 0.5).
    pub depth_threshold: Option<f32>,
}

/// `[lighting]`: present means on; unset coefficients keep their defaults.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightingSection {
    /// false turns lighting off (e.g. to override a file from the command line).
    pub enabled: Option<bool>,
    /// Ambient coefficient.
    pub ambient: Option<f32>,
    /// Diffuse coefficient.
    pub diffuse: Option<f32>,
    /// Specular coefficient.
    pub specular: Option<f32>,
    /// Specular exponent.
    pub shininess: Option<f32>,
}

/// Defaults that differ between subcommands (the study renders smaller, with
/// no early termination); a file or a flag overrides them.
#[derive(Debug, Clone, Copy)]
pub struct Defaults {
    /// Image size.
    pub size: [u32; 2],
    /// Early-termination opacity.
    pub termination: f32,
}

impl Defaults {
    /// `render`, `compare`, `fit-error`: the built-in scene's.
    pub const RENDER: Defaults = Defaults {
        size: DEFAULT_IMAGE_SIZE,
        termination: Sampling::DEFAULT_TERMINATION,
    };
}

impl SceneFile {
    /// Reads a scene file; relative paths in it are made relative to its folder.
    pub fn read(path: &Path) -> Result<SceneFile> {
        let shown = path.display().to_string();
        let io = |source| Error::Io {
            path: shown.clone(),
            cause: source,
        };
        let length = std::fs::metadata(path).map_err(io)?.len();
        if length > MAX_SCENE_FILE_BYTES {
            return Err(Error::input(format!(
                "{shown}: {length} bytes is too large for a scene file (limit {MAX_SCENE_FILE_BYTES})"
            )));
        }
        let bytes = std::fs::read(path).map_err(io)?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|e| Error::input(format!("{shown}: not UTF-8 text ({e})")))?;
        let mut file = SceneFile::parse(text).map_err(|e| Error::input(format!("{shown}: {e}")))?;
        let base = path.parent().unwrap_or(Path::new(""));
        file.resolve_paths(base);
        Ok(file)
    }

    /// Parses scene-file text (paths stay as written).
    pub fn parse(text: &str) -> Result<SceneFile> {
        toml::from_str(text).map_err(|e| Error::input(format!("bad scene file: {e}")))
    }

    /// Makes the file's relative paths relative to `base` (its folder).
    pub fn resolve_paths(&mut self, base: &Path) {
        for path in [&mut self.volume.path, &mut self.transfer.paraview]
            .into_iter()
            .flatten()
        {
            if path.is_relative() {
                *path = base.join(&*path);
            }
        }
    }

    /// This scene with `over`'s keys replacing its own (command-line flags
    /// over a file). Keys that describe one thing together are replaced
    /// together: another volume drops the file's layout and window, another
    /// transfer function the whole section, an orbit the eye and vice versa.
    pub fn overlay(mut self, over: SceneFile) -> SceneFile {
        macro_rules! take {
            ($section:ident: $($key:ident),+) => {
                $( if over.$section.$key.is_some() { self.$section.$key = over.$section.$key; } )+
            };
        }
        let v = &over.volume;
        if v.path.is_some() || v.marschner_lobb_size.is_some() {
            self.volume = VolumeSection::default();
        }
        take!(volume: path, dims, voxel_type, spacing, big_endian, marschner_lobb_size, window, memory_budget, crop);
        if !over.clip.is_empty() {
            self.clip = over.clip; // the flags' planes replace the file's
        }
        // The transfer function is replaced whole; its gradient opacity,
        // a function of its own, only where given.
        let mut transfer = over.transfer;
        let gradient_opacity = transfer.gradient_opacity.take();
        if transfer != TransferSection::default() {
            transfer.gradient_opacity = self.transfer.gradient_opacity.take();
            self.transfer = transfer;
        }
        if gradient_opacity.is_some() {
            self.transfer.gradient_opacity = gradient_opacity;
        }
        let c = &over.camera;
        if c.eye.is_some() || c.target.is_some() || c.up.is_some() {
            (
                self.camera.azimuth,
                self.camera.elevation,
                self.camera.distance,
            ) = (None, None, None);
        }
        if c.azimuth.is_some() || c.elevation.is_some() || c.distance.is_some() {
            (self.camera.eye, self.camera.target, self.camera.up) = (None, None, None);
        }
        take!(camera: projection, azimuth, elevation, distance, eye, target, up, fov, view_height, size, background);
        take!(sampling: oversample, correction, termination, jitter, jitter_seed, skip_empty, interpolation, blend, depth_threshold);
        match (self.lighting.as_mut(), over.lighting) {
            (_, None) => {}
            (None, Some(l)) => self.lighting = Some(l),
            (Some(base), Some(l)) => {
                if l.enabled.is_some() {
                    base.enabled = l.enabled;
                }
                for (to, from) in [
                    (&mut base.ambient, l.ambient),
                    (&mut base.diffuse, l.diffuse),
                    (&mut base.specular, l.specular),
                    (&mut base.shininess, l.shininess),
                ] {
                    if from.is_some() {
                        *to = from;
                    }
                }
            }
        }
        self
    }

    /// Builds and validates the scene (reads the volume and any preset file).
    pub fn build(&self, defaults: Defaults) -> Result<Scene> {
        let (volume, default_window) = self.volume()?;
        let built_in = self.volume.path.is_none();
        let settings = self.settings(defaults, volume.grid(), built_in, || Ok(default_window))?;
        Ok(settings.with_volume(volume))
    }

    /// Builds and validates the scene of `volume`, a volume given in memory
    /// (by the Python package): the `[volume]` keys that say where voxels
    /// come from (path, raw layout, the built-in signal's) must be unset;
    /// the default window is the voxels' range, the default transfer
    /// function `ramp`, as for a file.
    pub fn build_around(&self, volume: Volume, defaults: Defaults) -> Result<Scene> {
        let v = &self.volume;
        let from_elsewhere = v.path.is_some()
            || v.dims.is_some()
            || v.voxel_type.is_some()
            || v.spacing.is_some()
            || v.big_endian.is_some()
            || v.marschner_lobb_size.is_some();
        if from_elsewhere {
            return Err(Error::input(
                "a volume given in memory takes no path, dims, type, spacing, byte order or built-in size from the scene",
            ));
        }
        let default_window = || {
            let (lo, hi) = volume.voxels().range();
            Ok(usable_window(lo, hi))
        };
        let settings = self.settings(defaults, volume.grid(), false, default_window)?;
        Ok(settings.with_volume(volume))
    }

    /// The memory budget, in bytes, where one is given.
    pub fn memory_budget(&self) -> Result<Option<u64>> {
        self.volume
            .memory_budget
            .as_ref()
            .map(MemoryBudget::bytes)
            .transpose()
    }

    /// The scene's settings and its volume as a source to read a box at a
    /// time: the file (`build_streamed`), or the built-in signal made box by
    /// box (`MarschnerLobb`), never all of it in memory.
    pub fn build_source(&self, defaults: Defaults) -> Result<(Settings, Box<dyn VolumeSource>)> {
        if let Some((file, settings)) = self.build_streamed(defaults)? {
            return Ok((settings, Box::new(file)));
        }
        let (source, window) = self.built_in()?;
        let settings = self.settings(defaults, source.grid(), true, || Ok(window))?;
        Ok((settings, Box::new(source)))
    }

    /// The volume file opened for reading a brick at a time, and the
    /// scene's settings for it (its default window from one pass over the
    /// file, where none is given); `None` for the built-in volume, which
    /// has no file.
    pub fn build_streamed(&self, defaults: Defaults) -> Result<Option<(VolumeFile, Settings)>> {
        self.build_streamed_with(defaults, VolumeFile::range)
    }

    /// `build_streamed` with the file's value range from `range` (where no
    /// window is set): a distributed render's ranks each read their share.
    pub fn build_streamed_with(
        &self,
        defaults: Defaults,
        range: impl FnOnce(&VolumeFile) -> Result<(f64, f64)>,
    ) -> Result<Option<(VolumeFile, Settings)>> {
        let Some(path) = &self.volume.path else {
            return Ok(None);
        };
        let file = VolumeFile::open(path, self.raw_layout(path)?.as_ref())?;
        let settings = self.settings(defaults, file.grid(), false, || {
            let (lo, hi) = range(&file)?;
            Ok(usable_window(lo, hi))
        })?;
        Ok(Some((file, settings)))
    }

    /// Everything but the voxels, for a volume of shape `grid` whose
    /// default window `default_window` gives (called only where no window
    /// is set).
    fn settings(
        &self,
        defaults: Defaults,
        grid: Grid,
        built_in: bool,
        default_window: impl FnOnce() -> Result<[f64; 2]>,
    ) -> Result<Settings> {
        let window = match self.volume.window {
            Some(window) => window,
            None => default_window()?,
        };
        let transfer = self.transfer(window, built_in)?;
        let camera = self.camera(grid.extent(), defaults)?;
        let sampling = self.sampling(defaults)?;
        let lighting = match &self.lighting {
            Some(l) if l.enabled != Some(false) => {
                let d = Lighting::default();
                Some(Lighting {
                    ambient: l.ambient.unwrap_or(d.ambient),
                    diffuse: l.diffuse.unwrap_or(d.diffuse),
                    specular: l.specular.unwrap_or(d.specular),
                    shininess: l.shininess.unwrap_or(d.shininess),
                })
            }
            _ => None,
        };
        let settings = Settings {
            transfer,
            camera,
            sampling,
            lighting,
        };
        settings.validate()?;
        Ok(settings)
    }

    /// A raw volume's layout from the section's keys; `None` for NRRD files,
    /// which describe themselves.
    fn raw_layout(&self, path: &Path) -> Result<Option<RawLayout>> {
        let v = &self.volume;
        let voxel_type: Option<VoxelType> = v.voxel_type.as_deref().map(str::parse).transpose()?;
        match (v.dims, voxel_type) {
            (Some(dims), Some(voxel_type)) => Ok(Some(RawLayout {
                dims,
                voxel_type,
                spacing: v.spacing.unwrap_or([1.0; 3]),
                big_endian: v.big_endian.unwrap_or(false),
            })),
            (None, None) if v.spacing.is_none() && v.big_endian.is_none() => Ok(None),
            _ => Err(Error::input(format!(
                "{}: a raw volume needs both its dims (--dims XxYxZ) and its type (--type uint8|uint16|int8|int16|float32); \
                 a NRRD file describes itself",
                path.display()
            ))),
        }
    }

    /// The volume and its default window.
    fn volume(&self) -> Result<(Volume, [f64; 2])> {
        let v = &self.volume;
        let Some(path) = &v.path else {
            let (source, window) = self.built_in()?;
            return Ok((source.volume()?, window));
        };
        if v.marschner_lobb_size.is_some() {
            return Err(Error::input(
                "give either a volume path or the built-in volume's size, not both",
            ));
        }
        let volume = read_volume(path, self.raw_layout(path)?.as_ref())?;
        let (lo, hi) = volume.voxels().range();
        Ok((volume, usable_window(lo, hi)))
    }

    /// The built-in signal and its window, for a scene without a volume path.
    fn built_in(&self) -> Result<(MarschnerLobb, [f64; 2])> {
        let v = &self.volume;
        if v.dims.is_some() || v.spacing.is_some() || v.big_endian.is_some() {
            return Err(Error::input(
                "a raw volume's dims, spacing and byte order need a volume path too",
            ));
        }
        let voxel_type: Option<VoxelType> = v.voxel_type.as_deref().map(str::parse).transpose()?;
        // The built-in signal lies in [0, 1] by definition: its window is
        // that range in the chosen type's units.
        let to = voxel_type.unwrap_or(VoxelType::F32);
        let side = v.marschner_lobb_size.unwrap_or(DEFAULT_VOLUME_SIDE);
        let source = MarschnerLobb::new(side, to)?;
        Ok((source, [0.0, to.normalisation() as f64]))
    }

    fn transfer(&self, window: [f64; 2], built_in: bool) -> Result<TransferFunction> {
        let mut transfer = self.transfer_points(window, built_in)?;
        transfer.gradient_opacity = (self.transfer.gradient_opacity.clone())
            .map(GradientOpacity::new)
            .transpose()?;
        Ok(transfer)
    }

    /// The transfer function's colour and opacity points, the one way given.
    fn transfer_points(&self, window: [f64; 2], built_in: bool) -> Result<TransferFunction> {
        let t = &self.transfer;
        let given = [
            t.preset.is_some(),
            t.points.is_some(),
            t.colors.is_some() || t.opacities.is_some(),
            t.paraview.is_some(),
        ];
        if given.iter().filter(|&&g| g).count() > 1 {
            return Err(Error::input(
                "give the transfer function one way: a preset, points, colors + opacities, or a paraview file",
            ));
        }
        if t.paraview_name.is_some() && t.paraview.is_none() {
            return Err(Error::input("paraview_name needs a paraview preset file"));
        }
        if let Some(points) = &t.points {
            return TransferFunction::new(TransferFunction::parse_points(points)?, window);
        }
        if let Some(path) = &t.paraview {
            let preset = paraview::read_preset(path, t.paraview_name.as_deref())?;
            return TransferFunction::new(preset.control_points()?, window);
        }
        match (&t.colors, &t.opacities) {
            (Some(colors), Some(opacities)) => {
                let colors: Vec<(f32, [f32; 3])> =
                    colors.iter().map(|c| (c[0], [c[1], c[2], c[3]])).collect();
                let opacities: Vec<(f32, f32)> = opacities.iter().map(|o| (o[0], o[1])).collect();
                TransferFunction::from_channels(&colors, &opacities, window)
            }
            (None, None) => {
                let default = if built_in { "rings" } else { "ramp" };
                TransferFunction::preset(t.preset.as_deref().unwrap_or(default), window)
            }
            _ => Err(Error::input(
                "a transfer function from points needs both colors and opacities",
            )),
        }
    }

    fn camera(&self, extent: [f32; 3], defaults: Defaults) -> Result<Camera> {
        let c = &self.camera;
        let projection = match c.projection.as_deref() {
            None | Some("perspective") => Projection::Perspective,
            Some("orthographic") => Projection::Orthographic,
            Some(other) => {
                return Err(Error::input(format!(
                    "unknown projection '{other}' (expected perspective or orthographic)"
                )))
            }
        };
        let [width, height] = c.size.unwrap_or(defaults.size);
        let orbit = c.azimuth.is_some() || c.elevation.is_some() || c.distance.is_some();
        let mut camera = Camera::orbit(
            extent,
            c.azimuth.unwrap_or(DEFAULT_AZIMUTH),
            c.elevation.unwrap_or(DEFAULT_ELEVATION),
            projection,
            width,
            height,
        );
        match (c.eye, orbit) {
            (Some(_), true) => {
                return Err(Error::input(
                    "give the camera an orbit (azimuth, elevation, distance) or an eye, not both",
                ))
            }
            (Some(eye), false) => {
                camera.eye = Vec3::from(eye);
                camera.target = Vec3::from(c.target.unwrap_or([0.0; 3]));
                camera.up = Vec3::from(c.up.unwrap_or([0.0, 0.0, 1.0]));
            }
            (None, _) => {
                if c.target.is_some() || c.up.is_some() {
                    return Err(Error::input("a camera target or up vector needs an eye"));
                }
                if let Some(distance) = c.distance {
                    if !(distance.is_finite() && distance > 0.0) {
                        return Err(Error::input(format!(
                            "camera distance {distance} must be positive"
                        )));
                    }
                    camera.eye = camera.eye.normalize() * distance;
                }
            }
        }
        if let Some(fov) = c.fov {
            camera.fov_y_degrees = fov;
        }
        if let Some(height) = c.view_height {
            camera.view_height = height;
        }
        if let Some(background) = c.background {
            if background.iter().any(|x| !(0.0..=1.0).contains(x)) {
                return Err(Error::input(format!(
                    "background {background:?}: every channel must lie in [0, 1]"
                )));
            }
            camera.background = background;
        }
        Ok(camera)
    }

    fn sampling(&self, defaults: Defaults) -> Result<Sampling> {
        let s = &self.sampling;
        let blend = match &s.blend {
            None => Blend::default(),
            Some(name) => Blend::ALL
                .into_iter()
                .find(|b| b.name() == name)
                .ok_or_else(|| {
                    Error::input(format!(
                        "unknown blend '{name}' (expected composite, maximum, minimum or average)"
                    ))
                })?,
        };
        let correction = match &s.correction {
            // The projections composite nothing: no correction.
            None if blend.is_projection() => Correction::None,
            None => Sampling::default().correction,
            Some(name) => Correction::ALL
                .into_iter()
                .find(|c| c.name() == name)
                .ok_or_else(|| {
                    let names: Vec<_> = Correction::ALL.iter().map(|c| c.name()).collect();
                    Error::input(format!(
                        "unknown correction '{name}' (expected one of {})",
                        names.join(", ")
                    ))
                })?,
        };
        let interpolation = match &s.interpolation {
            None => Interpolation::default(),
            Some(name) => Interpolation::ALL
                .into_iter()
                .find(|i| i.name() == name)
                .ok_or_else(|| {
                    Error::input(format!(
                        "unknown interpolation '{name}' (expected exact or hardware)"
                    ))
                })?,
        };
        if s.jitter_seed.is_some() && s.jitter == Some(false) {
            return Err(Error::input("a jitter seed with jitter = false"));
        }
        let jitter = match (s.jitter, s.jitter_seed) {
            (Some(true), seed) | (None, seed @ Some(_)) => Some(seed.unwrap_or(0)),
            _ => None,
        };
        let (oversample, adaptive) = match s.oversample {
            None => (Sampling::default().oversample, None),
            Some(Oversample::Fixed(n)) => (n, None),
            Some(Oversample::Auto(error)) => Sampling::auto(error)?,
        };
        Ok(Sampling {
            oversample,
            adaptive,
            correction,
            termination: s.termination.unwrap_or(defaults.termination),
            jitter,
            skip_empty: s.skip_empty.unwrap_or(true),
            interpolation,
            blend,
            depth_threshold: s
                .depth_threshold
                .unwrap_or(Sampling::DEFAULT_DEPTH_THRESHOLD),
            cutaway: self.cutaway()?,
        })
    }

    /// The crop box and the clipping planes.
    fn cutaway(&self) -> Result<Cutaway> {
        if self.clip.len() > MAX_CLIP_PLANES {
            return Err(Error::input(format!(
                "{} clipping planes: at most {MAX_CLIP_PLANES}",
                self.clip.len()
            )));
        }
        let mut cutaway = Cutaway {
            crop: self
                .volume
                .crop
                .map(|c| [[c[0], c[1]], [c[2], c[3]], [c[4], c[5]]]),
            plane_count: self.clip.len(),
            ..Cutaway::default()
        };
        for (to, from) in cutaway.planes.iter_mut().zip(&self.clip) {
            *to = from.plane;
        }
        Ok(cutaway)
    }
}

/// A volume's default window, its value range: a constant volume still
/// gets a usable one.
fn usable_window(lo: f64, hi: f64) -> [f64; 2] {
    if hi > lo {
        [lo, hi]
    } else {
        [lo, lo + 1.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_file_is_the_built_in_scene() {
        let scene = SceneFile::parse("")
            .unwrap()
            .build(Defaults::RENDER)
            .unwrap();
        assert_eq!(scene, Scene::default_scene().unwrap());
    }

    #[test]
    fn keys_reach_the_scene() {
        let file = SceneFile::parse(
            "[volume]\nmarschner_lobb_size = 16\ntype = \"uint8\"\n\
             [transfer]\ncolors = [[0, 1, 0, 0], [1, 0, 0, 1]]\nopacities = [[0, 0], [1, 0.5]]\n\
             [camera]\nprojection = \"orthographic\"\nazimuth = 10\nsize = [40, 30]\nbackground = [0.1, 0.2, 0.3]\n\
             [sampling]\noversample = 3\ncorrection = \"pow-target\"\ntermination = 2\njitter_seed = 9\nskip_empty = false\n\
             interpolation = \"hardware\"\n\
             [lighting]\nspecular = 0.5\n",
        )
        .unwrap();
        let scene = file.build(Defaults::RENDER).unwrap();
        assert_eq!(scene.volume.dims(), [16; 3]);
        assert_eq!(scene.volume.voxel_type(), VoxelType::U8);
        assert_eq!(scene.transfer.window, [0.0, 255.0]);
        assert_eq!(scene.transfer.evaluate(1.0), [0.0, 0.0, 1.0, 0.5]);
        assert_eq!(scene.camera.projection, Projection::Orthographic);
        assert_eq!((scene.camera.width, scene.camera.height), (40, 30));
        assert_eq!(scene.camera.background, [0.1, 0.2, 0.3]);
        assert_eq!(scene.sampling.oversample, 3);
        assert_eq!(scene.sampling.correction, Correction::PowTarget);
        assert_eq!(scene.sampling.jitter, Some(9));
        assert!(!scene.sampling.skip_empty);
        assert_eq!(scene.sampling.interpolation, Interpolation::Hardware);
        assert_eq!(scene.lighting.unwrap().specular, 0.5);
        assert_eq!(scene.lighting.unwrap().ambient, Lighting::default().ambient);
    }

    #[test]
    fn flags_override_the_file_key_by_key() {
        let file = SceneFile::parse(
            "[camera]\neye = [0, -200, 0]\nfov = 20\n[sampling]\noversample = 3\n[lighting]\n",
        )
        .unwrap();
        let flags =
            SceneFile::parse("[camera]\nazimuth = 90\n[lighting]\nenabled = false\n").unwrap();
        let merged = file.overlay(flags);
        assert_eq!(merged.camera.eye, None); // an orbit replaces the eye
        assert_eq!(merged.camera.fov, Some(20.0)); // untouched keys stay
        assert_eq!(merged.sampling.oversample, Some(Oversample::Fixed(3)));
        assert_eq!(merged.build(Defaults::RENDER).unwrap().lighting, None);
    }

    #[test]
    fn errors_say_what_is_wrong() {
        for (text, expected) in [
            ("[camera]\nazimut = 3\n", "unknown field `azimut`"),
            ("[sampling]\noversample = \"five\"\n", "neither N"),
            (
                "[sampling]\ncorrection = \"fast\"\n",
                "unknown correction 'fast'",
            ),
            (
                "[sampling]\ninterpolation = \"cubic\"\n",
                "unknown interpolation 'cubic'",
            ),
            ("[camera]\nprojection = \"fisheye\"\n", "unknown projection"),
            ("[camera]\neye = [1, 2, 3]\nazimuth = 3\n", "not both"),
            ("[camera]\ntarget = [1, 2, 3]\n", "needs an eye"),
            ("[camera]\nbackground = [2, 0, 0]\n", "[0, 1]"),
            ("[camera]\ndistance = -1\n", "must be positive"),
            (
                "[transfer]\npreset = \"ramp\"\npoints = \"0:0,0,0,0\"\n",
                "one way",
            ),
            (
                "[transfer]\ncolors = [[0, 1, 1, 1]]\n",
                "both colors and opacities",
            ),
            ("[volume]\ndims = [2, 2, 2]\n", "need a volume path"),
            (
                "[sampling]\njitter = false\njitter_seed = 3\n",
                "jitter = false",
            ),
            ("[lighting]\nshininess = 0\n", "shininess positive"),
            ("[sampling]\noversample = 0\n", "outside 1..="),
            ("volume = 3\n", "invalid type"),
            ("[camera\n", "bad scene file"),
        ] {
            let result = SceneFile::parse(text).and_then(|f| f.build(Defaults::RENDER));
            let message = result.unwrap_err().to_string();
            assert!(message.contains(expected), "{text:?}: {message}");
        }
    }
}

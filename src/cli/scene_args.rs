//! The scene flags shared by every subcommand that renders.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use voxcast::scene::{DEFAULT_AZIMUTH, DEFAULT_ELEVATION, DEFAULT_IMAGE_SIZE, DEFAULT_VOLUME_SIDE};
use voxcast::transfer::TransferFunction;
use voxcast::volume::{marschner_lobb, read_volume, RawLayout};
use voxcast::{Camera, Correction, Projection, Sampling, Scene, VoxelType};

/// Scene flags: volume, transfer function, camera, sampling. Unset flags keep
/// the built-in scene's values.
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// Volume file: NRRD (recognised from the file), or raw (x fastest) with --dims and --type.
    #[arg(long, value_name = "PATH")]
    volume: Option<PathBuf>,
    /// Size of the raw volume, e.g. 256x256x128.
    #[arg(long, value_name = "XxYxZ")]
    dims: Option<String>,
    /// Voxel type of the raw volume.
    #[arg(long = "type", value_name = "uint8|uint16|int8|int16|float32")]
    voxel_type: Option<String>,
    /// Voxel spacing of the raw volume, e.g. 1,1,2.5.
    #[arg(long, value_name = "X,Y,Z", default_value = "1,1,1")]
    spacing: String,
    /// The raw volume's multi-byte voxels are big-endian.
    #[arg(long)]
    big_endian: bool,
    /// Side of the built-in Marschner-Lobb volume (when no --volume is given).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_VOLUME_SIDE)]
    ml_size: u32,
    /// The built-in volume's voxel type (its values are converted to it).
    #[arg(
        long,
        value_name = "uint8|uint16|int8|int16|float32",
        default_value = "float32"
    )]
    ml_type: String,
    /// Transfer function: a preset (rings, ramp) or points `x:r,g,b,a;...` with
    /// x in [0, 1] across the window. Default: rings for the built-in volume, ramp for files.
    #[arg(long, value_name = "PRESET|POINTS")]
    tf: Option<String>,
    /// Raw values mapped to the transfer function's ends (default: the data's range).
    #[arg(long, value_name = "LO,HI")]
    window: Option<String>,
    /// Camera projection.
    #[arg(long, value_enum, default_value_t = Projection::Perspective)]
    projection: Projection,
    /// Camera azimuth around the volume's z axis, degrees.
    #[arg(long, default_value_t = DEFAULT_AZIMUTH, allow_negative_numbers = true)]
    azimuth: f32,
    /// Camera elevation above the x-y plane, degrees.
    #[arg(long, default_value_t = DEFAULT_ELEVATION, allow_negative_numbers = true)]
    elevation: f32,
    /// Vertical field of view, degrees (perspective).
    #[arg(long)]
    fov: Option<f32>,
    /// Image size [default: 512x512; study: 256x256].
    #[arg(long, value_name = "WxH")]
    size: Option<String>,
    /// Background colour, e.g. 0.1,0.1,0.1.
    #[arg(long, value_name = "R,G,B", default_value = "0,0,0")]
    background: String,
    /// N: samples per voxel length.
    #[arg(long, value_name = "N", default_value_t = Sampling::default().oversample)]
    oversample: u32,
    /// Opacity correction.
    #[arg(long, value_enum, default_value_t = Sampling::default().correction)]
    correction: Correction,
    /// Early ray termination: stop a ray once its opacity reaches this (above 1:
    /// never) [default: 0.99; study: off].
    #[arg(long, value_name = "OPACITY")]
    termination: Option<f32>,
}

/// Defaults that differ between subcommands.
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

impl SceneArgs {
    /// Builds and validates the scene with the render defaults.
    pub fn build(&self) -> Result<Scene> {
        self.build_with(Defaults::RENDER)
    }

    /// True when no volume file is given: the built-in Marschner-Lobb volume.
    pub fn is_built_in(&self) -> bool {
        self.volume.is_none()
    }

    /// The volume file, if any.
    pub fn volume_path(&self) -> Option<&std::path::Path> {
        self.volume.as_deref()
    }

    /// This scene with another volume file (for studies over several scans).
    pub fn with_volume(&self, path: PathBuf) -> SceneArgs {
        SceneArgs {
            volume: Some(path),
            ..self.clone()
        }
    }

    /// Builds and validates the scene.
    pub fn build_with(&self, defaults: Defaults) -> Result<Scene> {
        // The built-in signal lies in [0, 1] by definition: its window is that
        // range in the chosen voxel type; a file's window is its data range.
        let (volume, default_tf, signal_window) = match &self.volume {
            Some(path) => {
                let raw = match (&self.dims, &self.voxel_type) {
                    (Some(dims), Some(voxel_type)) => Some(RawLayout {
                        dims: parse_list(dims, 'x', "--dims")?,
                        voxel_type: voxel_type.parse()?,
                        spacing: parse_list(&self.spacing, ',', "--spacing")?,
                        big_endian: self.big_endian,
                    }),
                    (None, None) => None,
                    _ => bail!(
                        "a raw volume needs both --dims XxYxZ and --type uint8|uint16|int8|int16|float32"
                    ),
                };
                (read_volume(path, raw.as_ref())?, "ramp", None)
            }
            None => {
                if self.dims.is_some() || self.voxel_type.is_some() {
                    bail!("--dims and --type describe a raw file: give --volume PATH too");
                }
                let to: VoxelType = self.ml_type.parse()?;
                let full_scale = to.normalisation() as f64;
                (
                    marschner_lobb(self.ml_size)?.converted(to),
                    "rings",
                    Some([0.0, full_scale]),
                )
            }
        };
        let window = match (&self.window, signal_window) {
            (Some(text), _) => parse_list::<f64, 2>(text, ',', "--window")?,
            (None, Some(window)) => window,
            (None, None) => {
                let (lo, hi) = volume.voxels().range();
                // A constant volume still gets a usable window.
                if hi > lo {
                    [lo, hi]
                } else {
                    [lo, lo + 1.0]
                }
            }
        };
        let tf_text = self.tf.as_deref().unwrap_or(default_tf);
        let transfer = if tf_text.contains(':') {
            TransferFunction::new(TransferFunction::parse_points(tf_text)?, window)?
        } else {
            TransferFunction::preset(tf_text, window)?
        };
        let [width, height]: [u32; 2] = match &self.size {
            Some(text) => parse_list(text, 'x', "--size")?,
            None => defaults.size,
        };
        let mut camera = Camera::orbit(
            volume.extent(),
            self.azimuth,
            self.elevation,
            self.projection,
            width,
            height,
        );
        if let Some(fov) = self.fov {
            camera.fov_y_degrees = fov;
        }
        camera.background = parse_list(&self.background, ',', "--background")?;
        if camera.background.iter().any(|c| !(0.0..=1.0).contains(c)) {
            bail!("--background channels must lie in [0, 1]");
        }
        let sampling = Sampling {
            oversample: self.oversample,
            correction: self.correction,
            termination: self.termination.unwrap_or(defaults.termination),
            jitter: None,
        };
        let scene = Scene {
            volume,
            transfer,
            camera,
            sampling,
            lighting: None,
        };
        scene.validate()?;
        Ok(scene)
    }
}

/// Parses `N` numbers separated by `sep`, naming the flag in errors.
fn parse_list<T: std::str::FromStr, const N: usize>(
    text: &str,
    sep: char,
    flag: &str,
) -> Result<[T; N]> {
    let values: Vec<T> = text
        .split(sep)
        .map(|part| part.trim().parse::<T>())
        .collect::<std::result::Result<_, _>>()
        .ok()
        .with_context(|| format!("{flag} '{text}': expected {N} numbers separated by '{sep}'"))?;
    values
        .try_into()
        .ok()
        .with_context(|| format!("{flag} '{text}': expected {N} numbers separated by '{sep}'"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        scene: SceneArgs,
    }

    #[test]
    fn no_flags_give_the_built_in_scene() {
        let args = Wrapper::parse_from(["voxcast"]);
        assert_eq!(args.scene.build().unwrap(), Scene::default_scene().unwrap());
    }
}

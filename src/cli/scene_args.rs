//! The scene flags shared by every subcommand that renders. They build a
//! `SceneFile` of their own, laid over the `--scene` file (if any) key by key,
//! so a flag always wins over the file and the file over the defaults.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use voxcast::gradient_opacity::GradientOpacity;
use voxcast::scene_file::{
    CameraSection, ClipSection, Defaults, LightingSection, MemoryBudget, Oversample,
    SamplingSection, SceneFile, TransferSection, VolumeSection,
};
use voxcast::{Blend, Correction, Interpolation, Projection, Scene};

/// Scene flags: a scene file, and volume, transfer function, camera and
/// sampling flags that override it. Unset, everything keeps the built-in
/// scene's values.
#[derive(Args, Debug, Clone, Default)]
pub struct SceneArgs {
    /// Scene file (TOML: volume, transfer, camera, sampling, lighting); the other flags override it.
    #[arg(long, value_name = "PATH")]
    scene: Option<PathBuf>,
    /// Volume file: NRRD (recognised from the file), or raw (x fastest) with --dims and --type.
    #[arg(long, value_name = "PATH")]
    volume: Option<PathBuf>,
    /// Size of the raw volume, e.g. 256x256x128.
    #[arg(long, value_name = "XxYxZ")]
    dims: Option<String>,
    /// Voxel type of the raw volume.
    #[arg(long = "type", value_name = "uint8|uint16|int8|int16|float32")]
    voxel_type: Option<String>,
    /// Voxel spacing of the raw volume, e.g. 1,1,2.5 [default: 1,1,1].
    #[arg(long, value_name = "X,Y,Z")]
    spacing: Option<String>,
    /// The raw volume's multi-byte voxels are big-endian.
    #[arg(long)]
    big_endian: bool,
    /// Side of the built-in Marschner-Lobb volume (when no volume file is given) [default: 64].
    #[arg(long, value_name = "N")]
    ml_size: Option<u32>,
    /// The built-in volume's voxel type (its values are converted to it) [default: float32].
    #[arg(long, value_name = "uint8|uint16|int8|int16|float32")]
    ml_type: Option<String>,
    /// Transfer function: a preset (rings, ramp) or points `x:r,g,b,a;...` with
    /// x in [0, 1] across the window. Default: rings for the built-in volume, ramp for files.
    #[arg(long, value_name = "PRESET|POINTS")]
    tf: Option<String>,
    /// Transfer function from a ParaView colour-map preset (JSON with RGBPoints and Points).
    #[arg(long, value_name = "PATH")]
    paraview: Option<PathBuf>,
    /// Which preset of a ParaView file holding several.
    #[arg(long, value_name = "NAME")]
    paraview_name: Option<String>,
    /// Gradient-magnitude opacity: `m:f;...`, the opacity times factor f in
    /// [0, 1] at gradient magnitude m (raw values per world unit), linear
    /// between points.
    #[arg(long, value_name = "POINTS")]
    gradient_opacity: Option<String>,
    /// Raw values mapped to the transfer function's ends (default: the data's range).
    #[arg(long, value_name = "LO,HI", allow_hyphen_values = true)]
    window: Option<String>,
    /// Device memory per process (bytes, or with KiB, MiB, GiB): the volume
    /// renders in bricks that fit, read from its file a brick at a time.
    #[arg(long, value_name = "SIZE")]
    memory_budget: Option<String>,
    /// Camera projection [default: perspective].
    #[arg(long, value_enum)]
    projection: Option<Projection>,
    /// Camera azimuth around the volume's z axis, degrees [default: 30].
    #[arg(long, allow_negative_numbers = true)]
    azimuth: Option<f32>,
    /// Camera elevation above the x-y plane, degrees [default: 45].
    #[arg(long, allow_negative_numbers = true)]
    elevation: Option<f32>,
    /// Camera distance from the volume's centre [default: frames the volume].
    #[arg(long)]
    distance: Option<f32>,
    /// Camera eye, world units (the volume is centred on the origin, z up), instead of an orbit.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    eye: Option<String>,
    /// The point the eye looks at [default: 0,0,0].
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    target: Option<String>,
    /// Up on screen [default: 0,0,1].
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    up: Option<String>,
    /// Vertical field of view, degrees (perspective) [default: 30].
    #[arg(long)]
    fov: Option<f32>,
    /// Image size [default: 512x512; study: 256x256].
    #[arg(long, value_name = "WxH")]
    size: Option<String>,
    /// Background colour [default: 0,0,0].
    #[arg(long, value_name = "R,G,B")]
    background: Option<String>,
    /// N: samples per voxel length [default: 5], or auto:E: N from 1 to 8
    /// per brick, for the error target E (e.g. auto:0.002).
    #[arg(long, value_name = "N|auto:E")]
    oversample: Option<Oversample>,
    /// Opacity correction [default: polyfit].
    #[arg(long, value_enum)]
    correction: Option<Correction>,
    /// Early ray termination: stop a ray once its opacity reaches this (above 1:
    /// never) [default: 0.99; study: off].
    #[arg(long, value_name = "OPACITY")]
    termination: Option<f32>,
    /// Seeded jitter of the ray starts (the same seed, the same image).
    #[arg(long, value_name = "SEED")]
    jitter: Option<u32>,
    /// Turn off a scene file's jitter.
    #[arg(long, conflicts_with = "jitter")]
    no_jitter: bool,
    /// Gradient-based Blinn-Phong shading with a headlight.
    #[arg(long)]
    lighting: bool,
    /// Turn off a scene file's lighting.
    #[arg(long, conflicts_with = "lighting")]
    no_lighting: bool,
    /// Turn off empty-space skipping (for comparisons: the same image, more samples).
    #[arg(long)]
    no_skip_empty: bool,
    /// Volume reconstruction: exact (8 loads, f32 weights) or hardware (the
    /// device's trilinear filter, faster where it has one, not exact; GPU
    /// only) [default: exact].
    #[arg(long, value_enum)]
    interpolation: Option<Interpolation>,
    /// How a ray's samples make its pixel: composited, or the transfer
    /// function at their maximum, minimum or mean value (no correction,
    /// lighting or skipping) [default: composite].
    #[arg(long, value_enum)]
    blend: Option<Blend>,
    /// Keep only the voxels X0..=X1, Y0..=Y1, Z0..=Z1 (voxel coordinates):
    /// the rest of the volume drops out of the render; the rays' samples
    /// stay those of the whole volume.
    #[arg(long, value_name = "X0,X1,Y0,Y1,Z0,Z1")]
    crop: Option<String>,
    /// A clipping plane, keeping the side where NX x + NY y + NZ z + D >= 0
    /// (world units, the volume centred on the origin); up to 6, each
    /// `--clip` one more; they replace a scene file's.
    #[arg(long, value_name = "NX,NY,NZ,D", allow_hyphen_values = true)]
    clip: Vec<String>,
    /// The accumulated opacity at which --out-depth takes a ray's depth, in
    /// (0, 1] [default: 0.5].
    #[arg(long, value_name = "OPACITY")]
    depth_threshold: Option<f32>,
}

impl SceneArgs {
    /// Builds and validates the scene with the render defaults.
    pub fn build(&self) -> Result<Scene> {
        self.build_with(Defaults::RENDER)
    }

    /// The scene file with the flags laid over it (reads the file).
    pub fn file(&self) -> Result<SceneFile> {
        let file = match &self.scene {
            Some(path) => SceneFile::read(path)?,
            None => SceneFile::default(),
        };
        Ok(file.overlay(self.flags()?))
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
        Ok(self.file()?.build(defaults)?)
    }

    /// The flags as a scene file of their own (unset flags: no key).
    fn flags(&self) -> Result<SceneFile> {
        if self.ml_type.is_some() && self.voxel_type.is_some() {
            bail!("--type describes a raw file and --ml-type the built-in volume: give one");
        }
        if (self.dims.is_some() || self.voxel_type.is_some()) && self.volume.is_none() {
            bail!("--dims and --type describe a raw file: give --volume PATH too");
        }
        let triple = |text: &Option<String>, flag| -> Result<Option<[f32; 3]>> {
            text.as_deref()
                .map(|t| parse_list(t, ',', flag))
                .transpose()
        };
        Ok(SceneFile {
            volume: VolumeSection {
                path: self.volume.clone(),
                dims: self
                    .dims
                    .as_deref()
                    .map(|t| parse_list(t, 'x', "--dims"))
                    .transpose()?,
                voxel_type: self.voxel_type.clone().or(self.ml_type.clone()),
                spacing: triple(&self.spacing, "--spacing")?,
                big_endian: self.big_endian.then_some(true),
                marschner_lobb_size: self.ml_size,
                window: self
                    .window
                    .as_deref()
                    .map(|t| parse_list(t, ',', "--window"))
                    .transpose()?,
                memory_budget: self.memory_budget.clone().map(MemoryBudget::Size),
                crop: self
                    .crop
                    .as_deref()
                    .map(|t| parse_list(t, ',', "--crop"))
                    .transpose()?,
            },
            clip: self
                .clip
                .iter()
                .map(|t| {
                    Ok(ClipSection {
                        plane: parse_list(t, ',', "--clip")?,
                    })
                })
                .collect::<Result<Vec<_>>>()?,
            transfer: TransferSection {
                preset: self.tf.clone().filter(|t| !t.contains(':')),
                points: self.tf.clone().filter(|t| t.contains(':')),
                paraview: self.paraview.clone(),
                paraview_name: self.paraview_name.clone(),
                gradient_opacity: (self.gradient_opacity.as_deref())
                    .map(|text| GradientOpacity::parse(text).map(|g| g.points().to_vec()))
                    .transpose()?,
                ..TransferSection::default()
            },
            camera: CameraSection {
                projection: self.projection.map(|p| {
                    match p {
                        Projection::Perspective => "perspective",
                        Projection::Orthographic => "orthographic",
                    }
                    .to_string()
                }),
                azimuth: self.azimuth,
                elevation: self.elevation,
                distance: self.distance,
                eye: triple(&self.eye, "--eye")?,
                target: triple(&self.target, "--target")?,
                up: triple(&self.up, "--up")?,
                fov: self.fov,
                view_height: None,
                size: self
                    .size
                    .as_deref()
                    .map(|t| parse_list(t, 'x', "--size"))
                    .transpose()?,
                background: triple(&self.background, "--background")?,
            },
            sampling: SamplingSection {
                oversample: self.oversample,
                correction: self.correction.map(|c| c.name().to_string()),
                termination: self.termination,
                jitter: match (self.jitter, self.no_jitter) {
                    (Some(_), _) => Some(true),
                    (None, true) => Some(false),
                    (None, false) => None,
                },
                jitter_seed: self.jitter,
                skip_empty: self.no_skip_empty.then_some(false),
                interpolation: self.interpolation.map(|i| i.name().to_string()),
                blend: self.blend.map(|b| b.name().to_string()),
                depth_threshold: self.depth_threshold,
            },
            lighting: match (self.lighting, self.no_lighting) {
                (true, _) => Some(LightingSection {
                    enabled: Some(true),
                    ..LightingSection::default()
                }),
                (false, true) => Some(LightingSection {
                    enabled: Some(false),
                    ..LightingSection::default()
                }),
                (false, false) => None,
            },
        })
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

    #[test]
    fn flags_override_a_scene_file() {
        let dir = std::env::temp_dir().join(format!("voxcast-scene-args-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scene.toml");
        std::fs::write(
            &path,
            "[sampling]\noversample = 3\ncorrection = \"exact\"\n[lighting]\n[camera]\nsize = [20, 10]\n",
        )
        .unwrap();
        let scene_flag = path.to_str().unwrap();
        let file_only = Wrapper::parse_from(["voxcast", "--scene", scene_flag]);
        let scene = file_only.scene.build().unwrap();
        assert_eq!(scene.sampling.oversample, 3);
        assert!(scene.lighting.is_some());
        let overridden = Wrapper::parse_from([
            "voxcast",
            "--scene",
            scene_flag,
            "--oversample",
            "8",
            "--no-lighting",
        ]);
        let scene = overridden.scene.build().unwrap();
        assert_eq!(scene.sampling.oversample, 8);
        assert_eq!(scene.sampling.correction, Correction::Exact); // from the file
        assert_eq!(scene.lighting, None);
        assert_eq!((scene.camera.width, scene.camera.height), (20, 10));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

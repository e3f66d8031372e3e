//! What a scene is: a volume, a transfer function, a camera and a sampling
//! plan. Nothing else.

use crate::adaptive::{Adaptive, MAX_AUTO_OVERSAMPLE};
use crate::camera::{Camera, Projection};
use crate::correction::{Correction, MAX_OVERSAMPLE, MAX_OVERSAMPLE_PER_SAMPLE};
use crate::preintegration::IntervalTable;
use crate::transfer::TransferFunction;
use crate::volume::{marschner_lobb, Volume};
use crate::{Error, Result};

/// How rays are sampled and composited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sampling {
    /// N: samples per voxel length (the unit step d0, the smallest spacing);
    /// with `adaptive`, the largest N a brick takes
    /// (`crate::adaptive::MAX_AUTO_OVERSAMPLE`).
    pub oversample: u32,
    /// Adaptive sampling (`--oversample auto:E`): N per brick of the
    /// empty-space grid, from 1 to `oversample`, for the error target E
    /// (`crate::adaptive`). `None`: N everywhere.
    pub adaptive: Option<Adaptive>,
    /// The opacity correction.
    pub correction: Correction,
    /// Early ray termination: a ray stops after the first segment at which its
    /// accumulated opacity reaches this value. 1 stops only once the ray is
    /// fully opaque in floating point (which changes nothing in the image);
    /// any value above 1 (e.g. `Sampling::NO_TERMINATION`) turns it off.
    pub termination: f32,
    /// Seeded jitter: each ray starts a pseudo-random [0, 1) unit steps past
    /// its box entry (the same seed gives the same image), trading wood-grain
    /// banding for noise. `None`: every ray starts at its box entry.
    pub jitter: Option<u32>,
    /// Empty-space skipping: leap over voxel segments whose brick holds no
    /// opacity under the transfer function (`crate::skip`). The image is
    /// the same bit for bit; only fewer samples are taken. On by default;
    /// off for comparisons.
    pub skip_empty: bool,
    /// How the volume is reconstructed between voxels (GPU only: the CPU
    /// reference is always exact).
    pub interpolation: Interpolation,
    /// How a ray's samples make its pixel: composited front to back, or one
    /// of the intensity projections (`Blend`).
    pub blend: Blend,
    /// The accumulated opacity at which a depth image takes a ray's depth
    /// (`--out-depth`), in (0, 1].
    pub depth_threshold: f32,
    /// What of the volume the rays keep: a crop box and clipping planes.
    pub cutaway: Cutaway,
}

/// The most clipping planes a scene takes.
pub const MAX_CLIP_PLANES: usize = 6;

/// How far outside its crop box a sample may lie and still be kept, in
/// voxels: a sample on a crop face stays whatever the rounding of its
/// position (a crop's faces then keep their voxels, as the cropped file's
/// faces do).
pub const CROP_MARGIN: f32 = 1e-3;

/// What of the volume a render keeps. The rays and their segments stay
/// those of the whole volume; a sample outside the crop box or on the
/// dropped side of a plane is transparent (nothing composited, a factor 1
/// in a segment's correction: the rule of the samples past a ray's exit in
/// its partial last segment), and takes no volume read.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Cutaway {
    /// Voxel coordinates kept per axis, the first and last (inclusive):
    /// `[[x0, x1], [y0, y1], [z0, z1]]`; `None` keeps them all.
    pub crop: Option<[[f32; 2]; 3]>,
    /// Clipping planes `(nx, ny, nz, d)` in world units (the volume centred
    /// on the origin), each keeping the side where `n . x + d >= 0`; the
    /// first `plane_count` are used.
    pub planes: [[f32; 4]; MAX_CLIP_PLANES],
    /// Planes in use.
    pub plane_count: usize,
}

impl Cutaway {
    /// Whether it drops anything: a crop box or a plane.
    pub fn is_active(&self) -> bool {
        self.crop.is_some() || self.plane_count > 0
    }

    /// The planes in use.
    pub fn planes(&self) -> &[[f32; 4]] {
        &self.planes[..self.plane_count]
    }

    /// Checks the crop box against a volume of `dims` voxels and the planes.
    pub fn validate(&self, dims: [u32; 3]) -> Result<()> {
        if let Some(crop) = self.crop {
            for (axis, ([lo, hi], d)) in crop.iter().zip(dims).enumerate() {
                let last = (d - 1) as f32;
                if !(lo.is_finite() && hi.is_finite() && 0.0 <= *lo && lo <= hi && *hi <= last) {
                    return Err(Error::input(format!(
                        "crop {lo}..{hi} on axis {} is not within the volume's voxels 0..{last} (first <= last)",
                        ["x", "y", "z"][axis]
                    )));
                }
            }
        }
        if self.plane_count > MAX_CLIP_PLANES {
            return Err(Error::input(format!(
                "{} clipping planes: at most {MAX_CLIP_PLANES}",
                self.plane_count
            )));
        }
        for plane in self.planes() {
            let normal = glam::Vec3::new(plane[0], plane[1], plane[2]);
            if !(plane.iter().all(|c| c.is_finite()) && normal.length() > 0.0) {
                return Err(Error::input(format!(
                    "clipping plane {plane:?}: its normal must be finite and not zero, its offset finite"
                )));
            }
        }
        Ok(())
    }
}

/// How a ray's samples make its pixel. The projections follow VTK's
/// MaximumIntensity, MinimumIntensity and AverageIntensity blend modes: the
/// pixel is the transfer function's colour and opacity at the largest,
/// smallest or mean window coordinate of the ray's samples,
/// `u = (value - window[0]) / (window[1] - window[0])` (unclamped; the
/// table clamps it to [0, 1] when it looks the pixel up), over the
/// background. They take no
/// opacity correction (they composite nothing), no lighting and no
/// empty-space skipping; N still sets the samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Blend {
    /// Front-to-back compositing with the opacity correction.
    #[default]
    Composite,
    /// The largest value along the ray (a MIP).
    Maximum,
    /// The smallest value along the ray.
    Minimum,
    /// The mean of the ray's samples.
    Average,
}

impl Blend {
    /// Every mode.
    pub const ALL: [Blend; 4] = [
        Blend::Composite,
        Blend::Maximum,
        Blend::Minimum,
        Blend::Average,
    ];

    /// The name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Blend::Composite => "composite",
            Blend::Maximum => "maximum",
            Blend::Minimum => "minimum",
            Blend::Average => "average",
        }
    }

    /// An intensity projection (not compositing).
    pub fn is_projection(self) -> bool {
        self != Blend::Composite
    }
}

/// How a sample's value is reconstructed from the 8 voxels around it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Trilinear in f32 from 8 loads (the CPU reference's arithmetic).
    #[default]
    Exact,
    /// The device's trilinear filter (a sampled image with a linear
    /// sampler): one texture read, with weights of a few fractional bits
    /// (NVIDIA documents 8), so not exact.
    Hardware,
}

impl Interpolation {
    /// Every mode.
    pub const ALL: [Interpolation; 2] = [Interpolation::Exact, Interpolation::Hardware];

    /// The name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Interpolation::Exact => "exact",
            Interpolation::Hardware => "hardware",
        }
    }
}

impl Sampling {
    /// A termination threshold that no ray reaches.
    pub const NO_TERMINATION: f32 = 2.0;
    /// The default early-termination opacity.
    pub const DEFAULT_TERMINATION: f32 = 0.99;
    /// The default opacity of a depth image's depths.
    pub const DEFAULT_DEPTH_THRESHOLD: f32 = 0.5;

    /// Adaptive sampling for the error target `error`: N from 1 to
    /// `MAX_AUTO_OVERSAMPLE` per brick.
    pub fn auto(error: f32) -> Result<(u32, Option<Adaptive>)> {
        Ok((MAX_AUTO_OVERSAMPLE, Some(Adaptive::new(error)?)))
    }

    /// Whether rays leap over empty bricks: with `skip_empty`, and always
    /// with adaptive sampling (whose levels the empty-space grid holds; the
    /// image is the same either way); never for the projections, which
    /// sample every segment.
    pub fn skips_empty(&self) -> bool {
        (self.skip_empty || self.adaptive.is_some()) && !self.blend.is_projection()
    }
}

impl Default for Sampling {
    fn default() -> Self {
        Sampling {
            oversample: 5,
            adaptive: None,
            correction: Correction::Polyfit,
            termination: Sampling::DEFAULT_TERMINATION,
            jitter: None,
            skip_empty: true,
            interpolation: Interpolation::Exact,
            blend: Blend::Composite,
            depth_threshold: Sampling::DEFAULT_DEPTH_THRESHOLD,
            cutaway: Cutaway::default(),
        }
    }
}

/// Gradient-based Blinn-Phong shading with a headlight: a sample's colour
/// becomes `rgb (ambient + diffuse |n.l|) + specular |n.l|^shininess`, with the
/// normal from central differences of the volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Ambient coefficient.
    pub ambient: f32,
    /// Diffuse coefficient.
    pub diffuse: f32,
    /// Specular coefficient.
    pub specular: f32,
    /// Specular exponent.
    pub shininess: f32,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.3,
            shininess: 32.0,
        }
    }
}

/// Everything a frame depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The volume, in its native voxel type.
    pub volume: Volume,
    /// Colour and opacity per value.
    pub transfer: TransferFunction,
    /// The camera and its film.
    pub camera: Camera,
    /// N, correction, early termination, jitter.
    pub sampling: Sampling,
    /// Shading; `None` (the default) composites the transfer function's colours as they are.
    pub lighting: Option<Lighting>,
}

/// Side of the built-in Marschner-Lobb volume.
pub const DEFAULT_VOLUME_SIDE: u32 = 64;
/// The built-in camera's azimuth and elevation, degrees.
pub const DEFAULT_AZIMUTH: f32 = 30.0;
/// See `DEFAULT_AZIMUTH`.
pub const DEFAULT_ELEVATION: f32 = 45.0;
/// The built-in image size.
pub const DEFAULT_IMAGE_SIZE: [u32; 2] = [512, 512];

impl Scene {
    /// The built-in scene: the Marschner-Lobb signal on 64^3 floats with the
    /// `rings` transfer function over [0, 1], seen in perspective from above at
    /// an angle, 512x512, x5 oversampling with `polyfit`. `voxcast render` with
    /// no flags renders it.
    pub fn default_scene() -> Result<Scene> {
        let volume = marschner_lobb(DEFAULT_VOLUME_SIDE)?;
        let [width, height] = DEFAULT_IMAGE_SIZE;
        let camera = Camera::orbit(
            volume.extent(),
            DEFAULT_AZIMUTH,
            DEFAULT_ELEVATION,
            Projection::Perspective,
            width,
            height,
        );
        Ok(Scene {
            transfer: TransferFunction::preset("rings", [0.0, 1.0])?,
            volume,
            camera,
            sampling: Sampling::default(),
            lighting: None,
        })
    }

    /// Checks everything a renderer relies on.
    pub fn validate(&self) -> Result<()> {
        self.settings().validate()?;
        self.sampling.cutaway.validate(self.volume.dims())
    }

    /// The transfer-function table the renderers use: pre-corrected for a
    /// method baked into it (`table`), plain otherwise.
    pub fn table(&self) -> Vec<[f32; 4]> {
        table(&self.transfer, &self.sampling)
    }

    /// The interval table the renderers use (`Settings::interval_table`).
    pub fn interval_table(&self) -> Option<IntervalTable> {
        interval_table(&self.transfer, &self.sampling)
    }

    /// The table the ray caster binds (`Settings::bound_table`).
    pub fn bound_table(&self) -> Vec<[f32; 4]> {
        bound_table(&self.transfer, &self.sampling)
    }

    /// Everything but the volume.
    pub fn settings(&self) -> Settings {
        Settings {
            transfer: self.transfer.clone(),
            camera: self.camera.clone(),
            sampling: self.sampling,
            lighting: self.lighting,
        }
    }
}

/// Everything a frame depends on but the voxels: what a bricked render
/// (`crate::partition`) takes beside a volume it reads a brick at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Colour and opacity per value.
    pub transfer: TransferFunction,
    /// The camera and its film.
    pub camera: Camera,
    /// N, correction, early termination, jitter.
    pub sampling: Sampling,
    /// Shading; `None` composites the transfer function's colours as they are.
    pub lighting: Option<Lighting>,
}

impl Settings {
    /// The scene of these settings over `volume`.
    pub fn with_volume(self, volume: Volume) -> Scene {
        Scene {
            volume,
            transfer: self.transfer,
            camera: self.camera,
            sampling: self.sampling,
            lighting: self.lighting,
        }
    }

    /// Whether these settings can render in bricks: a bricked pass continues
    /// a composited ray, and the projections carry no such state yet.
    pub fn check_bricks(&self) -> Result<()> {
        if self.sampling.adaptive.is_some() {
            return Err(Error::input(
                "auto oversampling renders a volume that fits one device (its levels live in one empty-space grid): give bricks (--memory-budget, mpirun, a volume past the device's limits) a fixed --oversample N",
            ));
        }
        match self.sampling.blend.is_projection() {
            true => Err(Error::input(format!(
                "the {} projection renders a volume that fits one device: bricks (--memory-budget, mpirun, a volume past the device's limits) composite",
                self.sampling.blend.name()
            ))),
            false => Ok(()),
        }
    }

    /// Checks everything a renderer relies on (`Scene::validate`).
    pub fn validate(&self) -> Result<()> {
        validate(&self.camera, &self.sampling, self.lighting.as_ref())?;
        if self.transfer.gradient_opacity.is_some() && self.sampling.blend.is_projection() {
            return Err(Error::input(format!(
                "gradient opacity scales composited opacities; the {} projection composites none",
                self.sampling.blend.name()
            )));
        }
        Ok(())
    }

    /// Whether samples take a gradient: for lighting's normals or gradient
    /// opacity (a brick then needs one more ghost voxel a side).
    pub fn needs_gradient(&self) -> bool {
        self.lighting.is_some() || self.transfer.gradient_opacity.is_some()
    }

    /// The transfer-function table the renderers use (`Scene::table`).
    pub fn table(&self) -> Vec<[f32; 4]> {
        table(&self.transfer, &self.sampling)
    }

    /// The pre-integrated interval table of the transfer function for N,
    /// where the correction is `preintegrated`.
    pub fn interval_table(&self) -> Option<IntervalTable> {
        interval_table(&self.transfer, &self.sampling)
    }

    /// The table the ray caster binds: `table`, or with adaptive sampling
    /// a row per level (`crate::adaptive::level_tables`). The skipping
    /// structures take `table` (every row has the same transparent entries).
    pub fn bound_table(&self) -> Vec<[f32; 4]> {
        bound_table(&self.transfer, &self.sampling)
    }
}

/// Checks a scene's camera, sampling and lighting.
fn validate(camera: &Camera, s: &Sampling, lighting: Option<&Lighting>) -> Result<()> {
    camera.validate()?;
    // Per-segment corrections keep a segment in a private array.
    let max = if s.correction.is_per_segment() {
        MAX_OVERSAMPLE
    } else {
        MAX_OVERSAMPLE_PER_SAMPLE
    };
    if !(1..=max).contains(&s.oversample) {
        return Err(Error::input(format!(
            "oversampling {} is outside 1..={max} for the {} correction",
            s.oversample, s.correction
        )));
    }
    if let Some(target) = s.adaptive {
        Adaptive::new(target.error)?;
        if s.oversample != MAX_AUTO_OVERSAMPLE {
            return Err(Error::input(format!(
                "auto oversampling takes N up to {MAX_AUTO_OVERSAMPLE}, not {}",
                s.oversample
            )));
        }
        if s.correction.is_preintegrated() {
            return Err(Error::input(
                "auto oversampling does not take the preintegrated correction (its interval table is built for one N)",
            ));
        }
        if s.blend.is_projection() {
            return Err(Error::input(format!(
                "auto oversampling chooses N for compositing; the {} projection takes a fixed N",
                s.blend.name()
            )));
        }
    }
    if let Some(l) = lighting {
        let coefficients = [l.ambient, l.diffuse, l.specular];
        if coefficients.iter().any(|c| !(c.is_finite() && *c >= 0.0))
            || !(l.shininess.is_finite() && l.shininess > 0.0)
        {
            return Err(Error::input(format!(
                    "lighting coefficients must be finite and non-negative and the shininess positive, got {l:?}"
                )));
        }
    }
    if s.blend.is_projection() {
        if lighting.is_some() {
            return Err(Error::input(format!(
                "lighting shades composited samples; the {} projection takes none",
                s.blend.name()
            )));
        }
        if s.correction != Correction::None {
            return Err(Error::input(format!(
                "the {} projection composites nothing, so it takes no opacity correction (correction none)",
                s.blend.name()
            )));
        }
    }
    if !(s.depth_threshold > 0.0 && s.depth_threshold <= 1.0) {
        return Err(Error::input(format!(
            "depth threshold {} is outside (0, 1]: a depth is where the accumulated opacity first reaches it",
            s.depth_threshold
        )));
    }
    if !(s.termination > 0.0 && s.termination.is_finite()) {
        return Err(Error::input(format!(
            "early-termination opacity {} must be positive (above 1 turns it off)",
            s.termination
        )));
    }
    Ok(())
}

/// The interval table of `transfer` for `sampling`, where it pre-integrates.
fn interval_table(transfer: &TransferFunction, sampling: &Sampling) -> Option<IntervalTable> {
    sampling
        .correction
        .is_preintegrated()
        .then(|| IntervalTable::new(&transfer.table(), sampling.oversample))
}

/// The table the ray caster binds for `transfer` and `sampling`.
fn bound_table(transfer: &TransferFunction, sampling: &Sampling) -> Vec<[f32; 4]> {
    match sampling.adaptive {
        Some(_) => crate::adaptive::level_tables(transfer, sampling.correction.is_baked()),
        None => table(transfer, sampling),
    }
}

/// The table of `transfer` for `sampling`: pre-corrected for a method baked
/// into it (`table`), plain otherwise.
fn table(transfer: &TransferFunction, sampling: &Sampling) -> Vec<[f32; 4]> {
    match sampling.correction.is_baked() {
        true => transfer.corrected_table(sampling.oversample),
        false => transfer.table(),
    }
}

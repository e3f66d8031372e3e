//! The example scenes (examples/scenes/*.toml, one per volume in
//! ../shared/data) against their committed golden images (tests/golden/*.png),
//! by perceptual thresholds.

use std::path::{Path, PathBuf};

use super::Section;
use crate::gpu::Gpu;
use crate::image::Image;
use crate::metrics::{image_error, ImageError};
use crate::scene_file::{Defaults, SceneFile};
use crate::{Error, Result, Scene};

/// Golden images are small, to keep the repository and the tests light.
pub const GOLDEN_SIZE: [u32; 2] = [128, 128];

/// The scenes and their perceptual thresholds against the golden image:
/// (file stem, minimum SSIM of the 8-bit images, maximum RMSE in [0, 1]).
/// On the machine that blessed them the renders match exactly (SSIM 1, RMSE
/// 0). Other drivers and devices may fuse multiply-adds and approximate pow
/// and division: the CPU-GPU bound of 1e-3 a channel would give an RMSE of
/// at most 1e-3 and SSIM above 0.999. The thresholds sit between that and
/// what a real change costs: tests/integration/examples.rs
/// (`golden_thresholds_catch_small_changes`) measured what a two-pixel pan
/// or a 2% window shift costs on lavapipe: RMSE 0.011 (walnut, window) to
/// 0.117 (walnut, pan), SSIM 0.61 to 0.997; it fails if any such change
/// would pass.
pub const SCENES: &[(&str, f64, f64)] = &[
    ("engine", 0.995, 0.004),
    ("hydrogen", 0.995, 0.004),
    ("nucleon", 0.995, 0.004),
    ("walnut", 0.995, 0.004),
    ("mri_head", 0.995, 0.004),
];

/// A path in the repository voxcast was built from.
pub fn repository(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// The example scene `name` at the golden size.
pub fn example(name: &str) -> Result<Scene> {
    let path = repository(&format!("examples/scenes/{name}.toml"));
    let mut file = SceneFile::read(&path)?;
    file.camera.size = Some(GOLDEN_SIZE);
    file.build(Defaults::RENDER)
}

/// The committed golden image of `name`.
pub fn golden_path(name: &str) -> PathBuf {
    repository(&format!("tests/golden/{name}.png"))
}

/// An 8-bit RGB image as an image of opacity 1.
fn from_rgb8(rgb: &image::RgbImage) -> Image {
    Image {
        width: rgb.width(),
        height: rgb.height(),
        pixels: rgb
            .pixels()
            .map(|p| [p[0], p[1], p[2]].map(|c| c as f32 / 255.0))
            .map(|[r, g, b]| [r, g, b, 1.0])
            .collect(),
    }
}

/// An 8-bit PNG as an image (opacity 1).
pub fn load_png(path: &Path) -> Result<Image> {
    let rgb = image::open(path)
        .map_err(|e| Error::input(format!("{}: {e}", path.display())))?
        .to_rgb8();
    Ok(from_rgb8(&rgb))
}

/// The image as its PNG holds it (8 bits a channel, opacity 1).
pub fn quantised(image: &Image) -> Image {
    from_rgb8(&image.to_rgb8())
}

/// One example against its golden image.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GoldenResult {
    /// The example's name.
    pub name: String,
    /// The render's error against the golden image.
    pub error: ImageError,
    /// Whether it is within the example's thresholds.
    pub passed: bool,
}

/// Renders example `name` on `gpu` and measures it against its golden image.
pub fn check(gpu: &Gpu, name: &str, min_ssim: f64, max_rmse: f64) -> Result<GoldenResult> {
    let frame = crate::gpu::raycast::render(gpu, &example(name)?)?;
    let golden = load_png(&golden_path(name))?;
    let error = image_error(&quantised(&frame.image), &golden)?;
    Ok(GoldenResult {
        name: name.into(),
        error,
        passed: error.ssim >= min_ssim && error.rmse <= max_rmse,
    })
}

/// Every example against its golden image (`quick`: the first two) as a
/// section of the check, with each example's figures.
pub fn section(gpu: &Gpu, quick: bool) -> (Section, Vec<GoldenResult>) {
    let (mut section, started) = Section::start("goldens");
    let scenes = match quick {
        true => &SCENES[..2],
        false => SCENES,
    };
    let mut results = Vec::new();
    for &(name, min_ssim, max_rmse) in scenes {
        section.cases += 1;
        match check(gpu, name, min_ssim, max_rmse) {
            Ok(r) => {
                if !r.passed {
                    section.failures.push(format!(
                        "{name}: SSIM {:.4} (min {min_ssim}), RMSE {:.4} (max {max_rmse})",
                        r.error.ssim, r.error.rmse
                    ));
                }
                results.push(r);
            }
            Err(e) => section.failures.push(format!("{name}: {e}")),
        }
        let errors = gpu.take_validation_errors();
        section.failures.extend(
            errors
                .into_iter()
                .map(|e| format!("{name}: validation: {e}")),
        );
    }
    section.seconds = started.elapsed().as_secs_f64();
    (section, results)
}

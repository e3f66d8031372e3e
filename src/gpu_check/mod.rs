//! The device check behind `voxcast check` and `scripts/gpu-check.sh`: on a
//! device voxcast has never seen, every GPU result against the CPU reference
//! under the bounds that hold on any Vulkan device (`crate::compare`), and
//! the golden images and extreme scenes, each case named where it fails.
//! The integration tests render the same cases.

pub mod extremes;
pub mod goldens;
pub mod matrix;

use std::time::Instant;

use crate::compare::{FrameBound, FrameComparison, ImageBound};
use crate::gpu::raycast::GpuFrame;
use crate::gpu::Gpu;
use crate::{cpu, Result, Scene};

/// What one part of the check found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Section {
    /// The part: "matrix", "goldens", "extremes", ...
    pub name: String,
    /// Cases run.
    pub cases: usize,
    /// One line per failed case: what, where, by how much.
    pub failures: Vec<String>,
    /// The largest |GPU - CPU| over the cases, and its case.
    pub worst_max: (f64, String),
    /// The largest mean |GPU - CPU|, and its case.
    pub worst_mean: (f64, String),
    /// Pixels whose sample counts differ, over all cases.
    pub count_mismatches: usize,
    /// Pixels compared, over all cases.
    pub pixels: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
}

impl Section {
    /// An empty section, its clock started.
    fn start(name: &str) -> (Section, Instant) {
        let section = Section {
            name: name.into(),
            cases: 0,
            failures: Vec::new(),
            worst_max: (0.0, String::new()),
            worst_mean: (0.0, String::new()),
            count_mismatches: 0,
            pixels: 0,
            seconds: 0.0,
        };
        (section, Instant::now())
    }

    /// Records one GPU-CPU comparison of case `label` under `bound`.
    fn record(&mut self, label: &str, compared: &FrameComparison, bound: &FrameBound) {
        self.cases += 1;
        let d = &compared.matched;
        if d.max() > self.worst_max.0 {
            self.worst_max = (d.max(), label.into());
        }
        if d.mean() > self.worst_mean.0 {
            self.worst_mean = (d.mean(), label.into());
        }
        self.count_mismatches += compared.count_mismatches;
        self.pixels += compared.pixels;
        if let Err(e) = bound.check(compared) {
            self.failures.push(format!("{label}: {e}"));
        }
    }

    /// Whether every case passed.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

/// Renders `scene` on the GPU and on the CPU (f32) and compares the frames;
/// a value outside [0, 1] or not finite is reported as an error.
pub fn gpu_against_cpu(gpu: &Gpu, scene: &Scene) -> Result<FrameComparison> {
    let on_gpu = crate::gpu::raycast::render(gpu, scene)?;
    let on_cpu = cpu::render::<f32>(scene)?;
    for (who, image) in [("GPU", &on_gpu.image), ("CPU", &on_cpu.image)] {
        let sane = |v: &f32| v.is_finite() && (0.0..=1.0).contains(v);
        if let Some(i) = image.pixels.iter().position(|p| !p.iter().all(sane)) {
            return Err(crate::Error::input(format!(
                "the {who} image has {:?} at pixel {:?}",
                image.pixels[i],
                [i as u32 % image.width, i as u32 / image.width]
            )));
        }
    }
    FrameComparison::of(&on_gpu, &on_cpu)
}

/// Runs `scenes` (label, scene) GPU against CPU under `bound` as a section;
/// a render that fails is a failed case, not the end of the check.
pub fn compare_scenes(
    name: &str,
    gpu: &Gpu,
    scenes: impl IntoIterator<Item = (String, Scene)>,
    bound: &FrameBound,
) -> Section {
    section_of(name, gpu, scenes, bound, |scene| {
        gpu_against_cpu(gpu, scene)
    })
}

/// A streamed volume's frame against the frame of the volume read whole,
/// and quad texels' against voxel texels': no difference at all.
pub const SAME_FRAME: FrameBound = FrameBound {
    image: ImageBound {
        max_abs: 0.0,
        mean_abs: 0.0,
    },
    count_mismatch_share: 0.0,
};

/// Renders `scenes` (label, scene) with each volume streamed
/// (`PreparedScene::streamed`, in slabs of the fewest slices, read a box at
/// a time) and read whole, as a section under `SAME_FRAME`.
pub fn streamed_scenes(
    name: &str,
    gpu: &Gpu,
    scenes: impl IntoIterator<Item = (String, Scene)>,
) -> Section {
    use crate::gpu::raycast::{PreparedScene, Tuning};
    let thin = Tuning {
        slab_bytes: 1,
        ..Tuning::default()
    };
    section_of(name, gpu, scenes, &SAME_FRAME, |scene| {
        let source = crate::volume::ReadByBox(&scene.volume);
        let streamed = PreparedScene::streamed(gpu, &scene.settings(), &source, thin)?;
        let whole = crate::gpu::raycast::render(gpu, scene)?;
        compare_frames(&streamed.frame(gpu)?, &whole)
    })
}

/// Two GPU frames, pixel by pixel and sample count by sample count.
fn compare_frames(a: &GpuFrame, b: &GpuFrame) -> Result<FrameComparison> {
    FrameComparison::new(&a.image, &a.sample_counts, &b.image, &b.sample_counts)
}

/// Renders `scenes` (label, scene) with the volume's texels as quads and as
/// voxels (`Tuning::quads`, src/gpu/quads.rs), as a section under
/// `SAME_FRAME`: the same loads' values, so the same frames.
pub fn quad_scenes(
    name: &str,
    gpu: &Gpu,
    scenes: impl IntoIterator<Item = (String, Scene)>,
) -> Section {
    use crate::gpu::raycast::{PreparedScene, Tuning};
    let texels = |quads| Tuning {
        quads: Some(quads),
        ..Tuning::default()
    };
    section_of(name, gpu, scenes, &SAME_FRAME, |scene| {
        let quads = PreparedScene::with_tuning(gpu, scene, texels(true))?.frame(gpu)?;
        let voxels = PreparedScene::with_tuning(gpu, scene, texels(false))?.frame(gpu)?;
        compare_frames(&quads, &voxels)
    })
}

/// A section of `scenes`, each case's frames compared by `compare` under
/// `bound`: a render that fails, or a validation error, is a failed case.
fn section_of(
    name: &str,
    gpu: &Gpu,
    scenes: impl IntoIterator<Item = (String, Scene)>,
    bound: &FrameBound,
    compare: impl Fn(&Scene) -> Result<FrameComparison>,
) -> Section {
    let (mut section, started) = Section::start(name);
    for (label, scene) in scenes {
        match compare(&scene) {
            Ok(compared) => section.record(&label, &compared, bound),
            Err(e) => {
                section.cases += 1;
                section.failures.push(format!("{label}: {e}"));
            }
        }
        for error in gpu.take_validation_errors() {
            section
                .failures
                .push(format!("{label}: validation: {error}"));
        }
    }
    section.seconds = started.elapsed().as_secs_f64();
    section
}

#[cfg(test)]
mod tests {
    use super::{extremes, matrix};

    /// The counts docs/real-gpus.md states: 8 methods x 7 factors x 2
    /// projections x 5 voxel types; `--quick`: 3 factors, 2 types; adaptive
    /// sampling's 7 methods x 2 projections x 5 (`--quick`: 2) types.
    #[test]
    fn the_check_runs_the_cases_it_says() {
        assert_eq!(matrix::cases(false).len(), 560);
        assert_eq!(matrix::cases(true).len(), 96);
        assert_eq!(extremes::cases(false).len(), 208);
        assert_eq!(extremes::cases(true).len(), 104);
        assert_eq!(matrix::adaptive_cases(false).len(), 70);
        assert_eq!(matrix::adaptive_cases(true).len(), 28);
        assert_eq!(matrix::hardware_cases(false).len(), 10);
        assert_eq!(matrix::hardware_cases(true).len(), 4);
        assert_eq!(matrix::streamed_cases(false).len(), 20);
        assert_eq!(matrix::streamed_cases(true).len(), 8);
        assert_eq!(matrix::quad_cases(false).len(), 22);
        assert_eq!(matrix::quad_cases(true).len(), 10);
        // Early termination only where every sample is opaque.
        for (label, scene) in extremes::cases(false) {
            let terminates = scene.sampling.termination <= 1.0;
            assert_eq!(terminates, label.starts_with("opacity 1 "), "{label}");
        }
    }
}

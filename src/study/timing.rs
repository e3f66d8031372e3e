//! GPU timings: every method at one N, frame by frame in turn, so that drift
//! in a shared machine hits them alike.

use serde::Serialize;

use crate::correction::Correction;
use crate::gpu::raycast::{GpuFrame, PreparedScene};
use crate::gpu::Gpu;
use crate::scene::Scene;
use crate::{Error, Result};

/// One method's timings at one N.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// The method.
    pub method: Correction,
    /// N.
    pub oversample: u32,
    /// Median GPU time per frame (timestamp queries), ms.
    pub median_ms: f64,
    /// First and third quartile, ms.
    pub quartiles_ms: [f64; 2],
    /// Fastest and slowest frame, ms.
    pub range_ms: [f64; 2],
    /// Median over rounds of (this frame / the `none` frame of the same round);
    /// None when `none` is not measured.
    pub ratio_to_none: Option<f64>,
    /// Quartiles of that ratio.
    pub ratio_quartiles: Option<[f64; 2]>,
    /// Smallest and largest of that ratio: the spread a repeated run's median
    /// ratio is expected within.
    pub ratio_range: Option<[f64; 2]>,
    /// Samples taken per frame.
    pub samples: u64,
    /// Samples per second at the median time.
    pub samples_per_second: f64,
}

/// Told of the study's progress (for a progress bar).
pub trait Progress {
    /// One more frame rendered.
    fn tick(&self);
    /// A new phase begins.
    fn phase(&self, _what: &str) {}
}

/// No progress report.
impl Progress for () {
    fn tick(&self) {}
}

/// Times `methods` on `scene` at its N: `warmup` untimed rounds, then
/// `frames` rounds, each rendering every method once. Returns the timings and
/// the last frame of each method.
pub fn time_methods(
    gpu: &Gpu,
    scene: &Scene,
    methods: &[Correction],
    frames: usize,
    warmup: usize,
    progress: &dyn Progress,
) -> Result<(Vec<Timing>, Vec<GpuFrame>)> {
    let scenes: Vec<Scene> = methods
        .iter()
        .map(|&method| {
            let mut s = scene.clone();
            s.sampling.correction = method;
            s
        })
        .collect();
    let (times, last) = time_interleaved(gpu, &scenes, frames, warmup, progress)?;
    let none = methods.iter().position(|&m| m == Correction::None);
    let timings = methods
        .iter()
        .enumerate()
        .map(|(i, &method)| {
            let samples: u64 = last[i].sample_counts.iter().map(|&s| s as u64).sum();
            let median_ms = quantile(&times[i], 0.5);
            let ratios: Option<Vec<f64>> =
                none.map(|k| times[i].iter().zip(&times[k]).map(|(a, b)| a / b).collect());
            Timing {
                method,
                oversample: scene.sampling.oversample,
                median_ms,
                quartiles_ms: [quantile(&times[i], 0.25), quantile(&times[i], 0.75)],
                range_ms: [quantile(&times[i], 0.0), quantile(&times[i], 1.0)],
                ratio_to_none: ratios.as_ref().map(|r| quantile(r, 0.5)),
                ratio_quartiles: ratios
                    .as_ref()
                    .map(|r| [quantile(r, 0.25), quantile(r, 0.75)]),
                ratio_range: ratios
                    .as_ref()
                    .map(|r| [quantile(r, 0.0), quantile(r, 1.0)]),
                samples,
                samples_per_second: samples as f64 / (median_ms / 1e3),
            }
        })
        .collect();
    Ok((timings, last))
}

/// Times `scenes`: `warmup` untimed rounds, then `frames` rounds, each
/// rendering every scene once. Returns each scene's GPU ms per timed round
/// and its last frame.
pub fn time_interleaved(
    gpu: &Gpu,
    scenes: &[Scene],
    frames: usize,
    warmup: usize,
    progress: &dyn Progress,
) -> Result<(Vec<Vec<f64>>, Vec<GpuFrame>)> {
    if frames == 0 {
        return Err(Error::input("the study needs at least one timed frame"));
    }
    let prepared = scenes
        .iter()
        .map(|s| PreparedScene::new(gpu, s))
        .collect::<Result<Vec<_>>>()?;
    let mut times = vec![Vec::with_capacity(frames); scenes.len()];
    let mut last = Vec::new();
    for round in 0..warmup + frames {
        let mut frames_of_round = Vec::with_capacity(scenes.len());
        for (i, p) in prepared.iter().enumerate() {
            let frame = p.frame(gpu)?;
            let ms = frame.gpu_ms.ok_or_else(|| {
                Error::Unsupported("the study needs GPU timestamps, which this queue lacks".into())
            })?;
            if round >= warmup {
                times[i].push(ms);
            }
            frames_of_round.push(frame);
            progress.tick();
        }
        last = frames_of_round;
    }
    Ok((times, last))
}

/// The median of `values` (interpolated between the middle two).
pub fn median(values: &[f64]) -> f64 {
    quantile(values, 0.5)
}

/// The q-quantile (0..=1) by linear interpolation between order statistics.
fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let x = q * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    if i + 1 < v.len() {
        v[i] + f * (v[i + 1] - v[i])
    } else {
        v[i]
    }
}

#[cfg(test)]
mod tests {
    use super::quantile;

    #[test]
    fn quantiles_interpolate() {
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert_eq!(quantile(&v, 0.5), 2.5);
        assert_eq!(quantile(&[7.0], 0.5), 7.0);
    }
}

//! The speed/accuracy trade study: every method at every N, timed on the GPU
//! side by side (interleaved frame by frame) and measured against stated
//! references.

mod plot;
mod reference;
mod report;
mod timing;

pub use plot::{trade_plot, Series};
pub use reference::{analytic_marschner_lobb, converged_reference, unit_reference};
pub use report::{heat_map, write_markdown};
pub use timing::{time_methods, Progress, Timing};

use serde::Serialize;

use crate::correction::Correction;
use crate::metrics::ImageError;

/// What to measure.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// The methods, timed in this order within each round.
    pub methods: Vec<Correction>,
    /// The oversampling factors.
    pub factors: Vec<u32>,
    /// Timed frames per method and N (after the warm-up).
    pub frames: usize,
    /// Untimed frames per method and N first.
    pub warmup: usize,
    /// N of the converged reference (its own error is checked against 2N).
    pub reference_n: u32,
}

/// The error of one method at one N against each reference.
#[derive(Debug, Clone, Serialize)]
pub struct ErrorRow {
    /// The method.
    pub method: Correction,
    /// N.
    pub oversample: u32,
    /// Against the unit-sampling image (N = 1, no correction): what the paper's
    /// correction tries to preserve.
    pub vs_unit: ImageError,
    /// Against the converged reference (CPU, f64, pow at `reference_n`).
    pub vs_converged: ImageError,
    /// Against the continuous signal integrated along each ray (Marschner-Lobb only).
    pub vs_analytic: Option<ImageError>,
}

/// The converged reference's own error, against the reference at twice its N.
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceCheck {
    /// N of the reference.
    pub oversample: u32,
    /// Its error against the reference at 2N.
    pub vs_double: ImageError,
}

/// The paper's speed figures for one scene at one N (ratios of median GPU times).
#[derive(Debug, Clone, Serialize)]
pub struct SpeedRow {
    /// The scene's label.
    pub scene: String,
    /// N.
    pub oversample: u32,
    /// pow's correction cost over polyfit's: (pow - none) / (polyfit - none).
    pub correction_speedup: Option<f64>,
    /// Whole frame: pow / polyfit.
    pub frame_speedup_vs_pow: Option<f64>,
    /// Whole frame: table / polyfit.
    pub frame_speedup_vs_table: Option<f64>,
}

impl SpeedRow {
    /// The paper's figures from one scene's timings at N.
    pub fn from_timings(scene: &str, n: u32, timings: &[Timing]) -> SpeedRow {
        let median = |m: Correction| {
            timings
                .iter()
                .find(|t| t.method == m && t.oversample == n)
                .map(|t| t.median_ms)
        };
        let (none, pow, table, polyfit) = (
            median(Correction::None),
            median(Correction::Pow),
            median(Correction::Table),
            median(Correction::Polyfit),
        );
        let ratio = |a: Option<f64>, b: Option<f64>| Some(a? / b?);
        let cost = |m: Option<f64>| Some(m? - none?);
        SpeedRow {
            scene: scene.to_string(),
            oversample: n,
            correction_speedup: ratio(cost(pow), cost(polyfit)),
            frame_speedup_vs_pow: ratio(pow, polyfit),
            frame_speedup_vs_table: ratio(table, polyfit),
        }
    }
}

//! The paper's "approximation error" table: over every voxel segment the
//! rays of a scene traverse, how far each fast correction's factor p lies from
//! the exact root of its own target, and what that does to the segment's
//! composited opacity. Computed on the CPU in f64.

use rayon::prelude::*;
use serde::Serialize;

use crate::correction::{pow_target, Correction, Scheme, Target};
use crate::cpu::Bound;
use crate::scene::Scene;
use crate::{Error, Result};

/// Upper edges of the histogram's bins of |p_fit - p_exact|: [0, 1e-8), [1e-8, 1e-7), ... [0.1, 1].
pub const BIN_EDGES: [f64; 9] = [
    1e-8,
    1e-7,
    1e-6,
    1e-5,
    1e-4,
    1e-3,
    1e-2,
    1e-1,
    f64::INFINITY,
];

/// The statistics of one error over the non-empty segments.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// Largest.
    pub max: f64,
    /// Share of segments (0..1) with an error above 0.1.
    pub above_0_1: f64,
    /// Share above 0.01.
    pub above_0_01: f64,
    /// Segments per bin of `BIN_EDGES`.
    pub histogram: Vec<u64>,
}

/// One fast correction against the exact root of its own target.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodError {
    /// The fast correction.
    pub method: Correction,
    /// |p_fit - p_exact|.
    pub factor: ErrorStats,
    /// |A_fit - A_exact| for the segment's composited opacity A = 1 - prod (1 - p a_s).
    pub opacity: ErrorStats,
}

/// The fit-error report of a scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitError {
    /// N.
    pub oversample: u32,
    /// Segments the rays traverse, box entry to exit (early termination ignored).
    pub segments: u64,
    /// Segments with some opacity > 0: the statistics are over these.
    pub non_empty: u64,
    /// Non-empty segments whose unit sample is transparent: the paper's target
    /// makes them vanish (p = 0).
    pub unit_transparent: u64,
    /// The mean opacity the pow correction gives those segments (what they lose).
    pub unit_transparent_pow_opacity: f64,
    /// Every approximate per-segment method (`fitted_methods`).
    pub methods: Vec<MethodError>,
}

/// Running sums for `ErrorStats`.
#[derive(Debug, Clone, Default)]
struct Accumulator {
    count: u64,
    sum: f64,
    sum_sq: f64,
    max: f64,
    above_0_1: u64,
    above_0_01: u64,
    histogram: [u64; BIN_EDGES.len()],
}

impl Accumulator {
    fn add(&mut self, e: f64) {
        self.count += 1;
        self.sum += e;
        self.sum_sq += e * e;
        self.max = self.max.max(e);
        self.above_0_1 += (e > 0.1) as u64;
        self.above_0_01 += (e > 0.01) as u64;
        let bin = BIN_EDGES
            .iter()
            .position(|&edge| e < edge)
            .unwrap_or(BIN_EDGES.len() - 1);
        self.histogram[bin] += 1;
    }

    fn merge(mut self, o: &Accumulator) -> Self {
        self.count += o.count;
        self.sum += o.sum;
        self.sum_sq += o.sum_sq;
        self.max = self.max.max(o.max);
        self.above_0_1 += o.above_0_1;
        self.above_0_01 += o.above_0_01;
        for (h, x) in self.histogram.iter_mut().zip(o.histogram) {
            *h += x;
        }
        self
    }

    fn stats(&self) -> ErrorStats {
        let n = self.count.max(1) as f64;
        let mean = self.sum / n;
        ErrorStats {
            mean,
            std: (self.sum_sq / n - mean * mean).max(0.0).sqrt(),
            max: self.max,
            above_0_1: self.above_0_1 as f64 / n,
            above_0_01: self.above_0_01 as f64 / n,
            histogram: self.histogram.to_vec(),
        }
    }
}

/// A method measured: a per-segment method whose factor approximates the
/// root of its target.
#[derive(Debug, Clone, Copy)]
struct Fitted {
    method: Correction,
    /// Its factor, in f64.
    factor: fn(&[f64], f64) -> f64,
    target: Target,
}

/// The methods measured, in report order.
fn fitted_methods() -> Vec<Fitted> {
    Correction::ALL
        .into_iter()
        .filter_map(|method| match method.method::<f64>().scheme {
            Scheme::PerSegment {
                cpu,
                target,
                exact: false,
                ..
            } => Some(Fitted {
                method,
                factor: cpu,
                target,
            }),
            _ => None,
        })
        .collect()
}

#[derive(Debug, Clone)]
struct Totals {
    methods: Vec<Fitted>,
    segments: u64,
    non_empty: u64,
    unit_transparent: u64,
    unit_transparent_pow_opacity: f64,
    /// Per method of `methods`.
    factor: Vec<Accumulator>,
    opacity: Vec<Accumulator>,
}

impl Default for Totals {
    fn default() -> Self {
        let methods = fitted_methods();
        let count = methods.len();
        Totals {
            methods,
            segments: 0,
            non_empty: 0,
            unit_transparent: 0,
            unit_transparent_pow_opacity: 0.0,
            factor: vec![Accumulator::default(); count],
            opacity: vec![Accumulator::default(); count],
        }
    }
}

impl Totals {
    fn merge(mut self, o: &Totals) -> Totals {
        self.segments += o.segments;
        self.non_empty += o.non_empty;
        self.unit_transparent += o.unit_transparent;
        self.unit_transparent_pow_opacity += o.unit_transparent_pow_opacity;
        for i in 0..self.methods.len() {
            self.factor[i] = std::mem::take(&mut self.factor[i]).merge(&o.factor[i]);
            self.opacity[i] = std::mem::take(&mut self.opacity[i]).merge(&o.opacity[i]);
        }
        self
    }

    /// One segment's opacities (N slots).
    fn add(&mut self, a: &[f64]) {
        self.segments += 1;
        if a.iter().all(|&x| x <= 0.0) {
            return;
        }
        self.non_empty += 1;
        let inv_n = 1.0 / a.len() as f64;
        let opacity = |p: f64| 1.0 - a.iter().map(|&x| 1.0 - p * x).product::<f64>();
        if a[0] <= 0.0 {
            self.unit_transparent += 1;
            self.unit_transparent_pow_opacity += 1.0 - pow_target(a, inv_n);
        }
        for (i, m) in self.methods.iter().enumerate() {
            let (fit, exact) = ((m.factor)(a, inv_n), m.target.exact_root(a, inv_n));
            self.factor[i].add((fit - exact).abs());
            self.opacity[i].add((opacity(fit) - opacity(exact)).abs());
        }
    }
}

/// Measures the fit error over every segment of every ray of the scene (its
/// correction setting is ignored; N, volume, transfer function and camera count).
pub fn fit_error(scene: &Scene) -> Result<FitError> {
    if scene.sampling.adaptive.is_some() {
        return Err(Error::input(
            "fit-error measures the fits at one N: give --oversample N, not auto:E",
        ));
    }
    if scene.sampling.oversample < 2 {
        return Err(Error::input(
            "fit-error needs --oversample 2 or more (at N = 1 every fit is exact)",
        ));
    }
    let bound = Bound::<f64>::new(scene)?;
    let caster = bound.raycaster();
    let [width, height] = bound.size();
    let totals = (0..height)
        .into_par_iter()
        .map(|y| {
            let mut totals = Totals::default();
            for x in 0..width {
                let ray = caster.camera_ray([x, y]);
                caster.for_each_segment(&ray, [x, y], |a| totals.add(a));
            }
            totals
        })
        .reduce(Totals::default, |a, b| a.merge(&b));
    let methods = totals
        .methods
        .iter()
        .enumerate()
        .map(|(i, m)| MethodError {
            method: m.method,
            factor: totals.factor[i].stats(),
            opacity: totals.opacity[i].stats(),
        })
        .collect();
    Ok(FitError {
        oversample: scene.sampling.oversample,
        segments: totals.segments,
        non_empty: totals.non_empty,
        unit_transparent: totals.unit_transparent,
        unit_transparent_pow_opacity: totals.unit_transparent_pow_opacity
            / totals.unit_transparent.max(1) as f64,
        methods,
    })
}

//! The correction bench: the shader's correction functions
//! (shaders/correction.glsl, through shaders/correction_bench.comp) evaluated
//! on the GPU for a batch of segments, and the same evaluation with the CPU
//! port (src/correction.rs), so tests pin the shader's arithmetic itself.

use crate::correction::{composite, pow_correct, segment_factor, Correction, MAX_OVERSAMPLE};
use crate::cpu::real::V3;
use crate::gpu::Gpu;
use crate::{Error, Result};

/// Words per case: the sample count, then MAX_OVERSAMPLE opacities (the
/// shader's CASE_WORDS).
const CASE_WORDS: usize = 1 + MAX_OVERSAMPLE as usize;
/// Specialization constant of N in the bench shader.
pub(crate) const SPEC_OVERSAMPLE: u32 = 1;
const WORKGROUP: u32 = 64;

/// The per-segment methods the bench evaluates, in result order (the
/// shader's SEGMENT_METHODS).
pub fn segment_methods() -> Vec<Correction> {
    Correction::per_segment().collect()
}

/// Floats per result (the shader's RESULT_FLOATS): `BenchResult`'s.
fn result_floats() -> usize {
    2 + 2 * segment_methods().len()
}

/// What the bench computes for one segment.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchResult {
    /// p of each of `segment_methods()`.
    pub factor: Vec<f32>,
    /// The segment's composited opacity without correction, with `pow`, and
    /// with each of `segment_methods()`.
    pub opacity: Vec<f32>,
}

impl BenchResult {
    /// The result of the shader's layout: the factors, then the opacities.
    fn of(floats: &[f32]) -> Self {
        let methods = segment_methods().len();
        BenchResult {
            factor: floats[..methods].to_vec(),
            opacity: floats[methods..].to_vec(),
        }
    }
}

fn check(oversample: u32, cases: &[Vec<f32>]) -> Result<()> {
    if !(1..=MAX_OVERSAMPLE).contains(&oversample) {
        return Err(Error::input(format!(
            "bench N = {oversample} is outside 1..={MAX_OVERSAMPLE}"
        )));
    }
    if let Some(c) = cases
        .iter()
        .find(|c| c.is_empty() || c.len() > oversample as usize)
    {
        return Err(Error::input(format!(
            "a bench case holds {} samples; N = {oversample}",
            c.len()
        )));
    }
    Ok(())
}

/// Runs the cases (1..=N opacities each) through the shader's functions.
pub fn run_gpu(gpu: &Gpu, oversample: u32, cases: &[Vec<f32>]) -> Result<Vec<BenchResult>> {
    check(oversample, cases)?;
    let spirv = crate::shader::correction_bench()?;
    let kernel = gpu.kernel(&spirv, &[(SPEC_OVERSAMPLE, oversample)], WORKGROUP, 4)?;
    let mut words = vec![0u32; cases.len() * CASE_WORDS];
    for (case, row) in cases.iter().zip(words.chunks_exact_mut(CASE_WORDS)) {
        row[0] = case.len() as u32;
        for (slot, a) in row[1..].iter_mut().zip(case) {
            *slot = a.to_bits();
        }
    }
    let count = cases.len() as u32;
    let floats_per_case = result_floats();
    let out = gpu.run_kernel(
        &kernel,
        bytemuck::cast_slice(&words),
        cases.len() * floats_per_case * 4,
        &count.to_le_bytes(),
        count,
    )?;
    let floats: Vec<f32> = bytemuck::pod_collect_to_vec(&out.bytes);
    Ok(floats
        .chunks_exact(floats_per_case)
        .map(BenchResult::of)
        .collect())
}

/// The same evaluation on the CPU, in f32, as the bench shader's `main` does it.
pub fn run_cpu(oversample: u32, cases: &[Vec<f32>]) -> Result<Vec<BenchResult>> {
    check(oversample, cases)?;
    let n = oversample as usize;
    let inv_n = 1.0 / n as f32;
    Ok(cases
        .iter()
        .map(|case| {
            let mut a = [0.0f32; MAX_OVERSAMPLE as usize];
            a[..case.len()].copy_from_slice(case);
            let a = &a[..n];
            let factor: Vec<f32> = segment_methods()
                .into_iter()
                .map(|m| segment_factor(m, a, inv_n))
                .collect();
            let pow_alpha = composited(a.iter().map(|&x| pow_correct(x, inv_n)));
            let opacity_with = |p: f32| composited(a.iter().map(|&x| p * x));
            let mut opacity = vec![opacity_with(1.0), pow_alpha];
            opacity.extend(factor.iter().map(|&p| opacity_with(p)));
            BenchResult { factor, opacity }
        })
        .collect())
}

/// The opacity that compositing these sample opacities accumulates.
fn composited(opacities: impl Iterator<Item = f32>) -> f32 {
    let mut color = V3::default();
    let mut alpha = 0.0;
    for a in opacities {
        composite(&mut color, &mut alpha, V3::default(), a);
    }
    alpha
}

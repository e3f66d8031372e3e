//! Gradient-magnitude opacity (VTK's GradientOpacity): a sample's opacity
//! times a piecewise-linear factor of its gradient magnitude, so that
//! homogeneous regions fade and boundaries stay. The gradient is the one
//! lighting shades with (central differences one voxel apart); its magnitude
//! is in raw voxel values per world unit, as VTK measures it.
//!
//! The factor multiplies the opacity each sample classifies to, before any
//! correction a sample or a segment applies: `pow` and the per-segment
//! methods correct the modulated opacity `a g`. A correction baked into the
//! table cannot see `g`, so `table` corrects `a` and then multiplies, VTK's
//! choice: `g (1 - (1 - a)^(1/N))` where the converged image wants
//! `1 - (1 - a g)^(1/N)`.

use crate::cpu::real::Real;
use crate::{Error, Result};

/// The most points a gradient-opacity function has (the shader's
/// MAX_GRADIENT_POINTS: they travel in the uniform block).
pub const MAX_GRADIENT_POINTS: usize = 8;

/// A factor in [0, 1] per gradient magnitude: linear between points sorted
/// by magnitude (a repeated magnitude is a step), the end factors beyond them.
#[derive(Debug, Clone, PartialEq)]
pub struct GradientOpacity {
    points: Vec<[f32; 2]>,
}

impl GradientOpacity {
    /// Checks the points (magnitude, factor): 1 to MAX_GRADIENT_POINTS of
    /// them, magnitudes finite, non-negative and non-decreasing, factors in
    /// [0, 1] (a factor above 1 would make transparent space opaque behind
    /// empty-space skipping's back).
    pub fn new(points: Vec<[f32; 2]>) -> Result<Self> {
        if points.is_empty() || points.len() > MAX_GRADIENT_POINTS {
            return Err(Error::input(format!(
                "a gradient opacity takes 1 to {MAX_GRADIENT_POINTS} points (magnitude, factor), got {}",
                points.len()
            )));
        }
        for (i, &[m, f]) in points.iter().enumerate() {
            if !(m.is_finite() && m >= 0.0 && (0.0..=1.0).contains(&f)) {
                return Err(Error::input(format!(
                    "gradient opacity point {i} is ({m}, {f}): the magnitude must be finite and non-negative, the factor in [0, 1]"
                )));
            }
            if i > 0 && m < points[i - 1][0] {
                return Err(Error::input(format!(
                    "gradient opacity magnitudes must not decrease: point {i} ({m}) comes after {}",
                    points[i - 1][0]
                )));
            }
        }
        Ok(GradientOpacity { points })
    }

    /// Parses `m:f;m:f;...` (magnitude, factor), as the command line gives it.
    pub fn parse(text: &str) -> Result<Self> {
        let points = text
            .split(';')
            .filter(|s| !s.trim().is_empty())
            .map(|item| {
                let bad = || {
                    Error::input(format!(
                        "bad gradient opacity point '{item}': expected magnitude:factor with numbers"
                    ))
                };
                let (m, f) = item.split_once(':').ok_or_else(bad)?;
                Ok([
                    m.trim().parse().map_err(|_| bad())?,
                    f.trim().parse().map_err(|_| bad())?,
                ])
            })
            .collect::<Result<Vec<_>>>()?;
        GradientOpacity::new(points)
    }

    /// The points (magnitude, factor).
    pub fn points(&self) -> &[[f32; 2]] {
        &self.points
    }

    /// The factor at gradient magnitude `m`.
    pub fn factor<R: Real>(&self, m: R) -> R {
        let points: Vec<[R; 2]> = self.points.iter().map(|p| p.map(R::of)).collect();
        factor_of(&points, m)
    }
}

/// The factor of `points` (magnitude, factor; at least one) at magnitude
/// `m`: the shader's `gradient_factor` in the same order of operations, as
/// the CPU reference calls it.
pub fn factor_of<R: Real>(points: &[[R; 2]], m: R) -> R {
    let [m0, f0] = points[0];
    if m <= m0 {
        return f0;
    }
    for i in 1..points.len() {
        let [mb, fb] = points[i];
        if m <= mb {
            let [ma, fa] = points[i - 1];
            return fa + (m - ma) / (mb - ma) * (fb - fa);
        }
    }
    points[points.len() - 1][1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factor_is_linear_between_points_and_flat_beyond() {
        let g = GradientOpacity::parse("10:0; 30:1").unwrap();
        assert_eq!(g.factor(0.0f64), 0.0);
        assert_eq!(g.factor(10.0f64), 0.0);
        assert_eq!(g.factor(20.0f64), 0.5);
        assert_eq!(g.factor(30.0f64), 1.0);
        assert_eq!(g.factor(1e9f64), 1.0);
        // A step: a repeated magnitude, no division by zero.
        let step = GradientOpacity::new(vec![[0.0, 0.2], [5.0, 0.2], [5.0, 0.9]]).unwrap();
        assert_eq!(step.factor(5.0f32), 0.2);
        assert_eq!(step.factor(5.000_001f32), 0.9);
        assert_eq!(
            GradientOpacity::parse("3:0.4").unwrap().factor(100.0f32),
            0.4
        );
    }

    #[test]
    fn bad_points_are_refused_with_their_reason() {
        for (text, words) in [
            ("", "1 to 8 points"),
            ("1:0;2:0;3:0;4:0;5:0;6:0;7:0;8:0;9:0", "1 to 8 points"),
            ("0:1.5", "factor in [0, 1]"),
            ("-1:0.5", "non-negative"),
            ("nan:0.5", "finite"),
            ("5:0;2:1", "must not decrease"),
            ("5", "magnitude:factor"),
            ("a:b", "magnitude:factor"),
        ] {
            let e = GradientOpacity::parse(text).unwrap_err().to_string();
            assert!(e.contains(words), "{text:?}: {e}");
        }
    }
}

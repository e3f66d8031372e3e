//! Transfer functions: control points -> an RGBA table over a value window,
//! and the pre-corrected tables of the `table` method.

use crate::gradient_opacity::GradientOpacity;
use crate::{Error, Result};

/// Entries in the transfer-function table uploaded to the GPU (and used by the CPU).
pub const TABLE_SIZE: usize = 1024;

/// A control point: position in the window (0 = window start, 1 = window end)
/// and a colour with opacity (opacity for one voxel length).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlPoint {
    /// Position in [0, 1] across the window.
    pub x: f32,
    /// Red, green, blue, opacity, each in [0, 1].
    pub rgba: [f32; 4],
}

/// A piecewise-linear transfer function over a window of raw voxel values.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    points: Vec<ControlPoint>,
    /// Raw voxel values mapped to x = 0 and x = 1; values outside are clamped.
    pub window: [f64; 2],
    /// A factor of the opacity by gradient magnitude (`crate::gradient_opacity`).
    pub gradient_opacity: Option<GradientOpacity>,
}

impl TransferFunction {
    /// Checks the points (at least one, x in [0, 1] non-decreasing, channels in
    /// [0, 1], all finite) and the window (finite, start < end).
    pub fn new(points: Vec<ControlPoint>, window: [f64; 2]) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::input(
                "a transfer function needs at least one control point",
            ));
        }
        for (i, p) in points.iter().enumerate() {
            if !(0.0..=1.0).contains(&p.x) || p.rgba.iter().any(|c| !(0.0..=1.0).contains(c)) {
                return Err(Error::input(format!(
                    "transfer-function point {i} ({} : {:?}) must have x and every channel in [0, 1]",
                    p.x, p.rgba
                )));
            }
            if i > 0 && p.x < points[i - 1].x {
                return Err(Error::input(format!(
                    "transfer-function points must be sorted by x (point {i} at {} after {})",
                    p.x,
                    points[i - 1].x
                )));
            }
        }
        if !(window[0].is_finite() && window[1].is_finite() && window[0] < window[1]) {
            return Err(Error::input(format!(
                "the value window must be finite with start < end, got {window:?}"
            )));
        }
        Ok(TransferFunction {
            points,
            window,
            gradient_opacity: None,
        })
    }

    /// Parses `x:r,g,b,a;x:r,g,b,a;...` (x across the window, channels in [0, 1]).
    pub fn parse_points(text: &str) -> Result<Vec<ControlPoint>> {
        text.split(';')
            .filter(|s| !s.trim().is_empty())
            .map(|item| {
                let bad = || {
                    Error::input(format!(
                        "bad transfer-function point '{item}': expected x:r,g,b,a with numbers"
                    ))
                };
                let (x, rgba) = item.split_once(':').ok_or_else(bad)?;
                let x: f32 = x.trim().parse().map_err(|_| bad())?;
                let channels: Vec<f32> = rgba
                    .split(',')
                    .map(|c| c.trim().parse::<f32>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| bad())?;
                let rgba: [f32; 4] = channels.try_into().map_err(|_| bad())?;
                Ok(ControlPoint { x, rgba })
            })
            .collect()
    }

    /// A transfer function from separate colour points `(x, rgb)` and opacity
    /// points `(x, a)` (each sorted by x; a repeated x is a step): both are
    /// piecewise linear, so control points at the union of their positions
    /// (two at a step) give exactly the same function.
    pub fn from_channels(
        colors: &[(f32, [f32; 3])],
        opacities: &[(f32, f32)],
        window: [f64; 2],
    ) -> Result<Self> {
        if colors.is_empty() || opacities.is_empty() {
            return Err(Error::input(
                "a transfer function needs at least one colour and one opacity point",
            ));
        }
        for (name, xs) in [
            ("colour", colors.iter().map(|c| c.0).collect::<Vec<_>>()),
            ("opacity", opacities.iter().map(|o| o.0).collect()),
        ] {
            if let Some(i) = (1..xs.len()).find(|&i| xs[i].is_nan() || xs[i] < xs[i - 1]) {
                return Err(Error::input(format!(
                    "{name} points must be sorted by x (point {i} at {} after {})",
                    xs[i],
                    xs[i - 1]
                )));
            }
        }
        let mut xs: Vec<f32> = colors
            .iter()
            .map(|c| c.0)
            .chain(opacities.iter().map(|o| o.0))
            .collect();
        xs.sort_by(f32::total_cmp);
        xs.dedup();
        let mut points = Vec::new();
        for x in xs {
            let (c_left, c_right) = (left_limit(colors, x), right_limit(colors, x));
            let (a_left, a_right) = (left_limit(opacities, x), right_limit(opacities, x));
            let left = [c_left[0], c_left[1], c_left[2], a_left];
            let right = [c_right[0], c_right[1], c_right[2], a_right];
            points.push(ControlPoint { x, rgba: left });
            if right != left {
                points.push(ControlPoint { x, rgba: right });
            }
        }
        TransferFunction::new(points, window)
    }

    /// A named preset: `rings` (made for the Marschner-Lobb signal: a shell
    /// around 0.5) or `ramp` (opacity rising with the value, for scans).
    pub fn preset(name: &str, window: [f64; 2]) -> Result<Self> {
        let points = match name {
            // A translucent shell around rho = 0.5, the level set whose ripples are
            // the signal's rings; blue below it, gold at it, red above.
            "rings" => vec![
                ControlPoint {
                    x: 0.0,
                    rgba: [0.0, 0.0, 0.0, 0.0],
                },
                ControlPoint {
                    x: 0.38,
                    rgba: [0.1, 0.3, 1.0, 0.0],
                },
                ControlPoint {
                    x: 0.5,
                    rgba: [1.0, 0.85, 0.3, 0.7],
                },
                ControlPoint {
                    x: 0.62,
                    rgba: [1.0, 0.2, 0.1, 0.0],
                },
                ControlPoint {
                    x: 1.0,
                    rgba: [1.0, 0.2, 0.1, 0.0],
                },
            ],
            "ramp" => vec![
                ControlPoint {
                    x: 0.0,
                    rgba: [0.0, 0.0, 0.0, 0.0],
                },
                ControlPoint {
                    x: 0.15,
                    rgba: [0.6, 0.3, 0.2, 0.0],
                },
                ControlPoint {
                    x: 0.5,
                    rgba: [0.9, 0.7, 0.5, 0.2],
                },
                ControlPoint {
                    x: 1.0,
                    rgba: [1.0, 1.0, 0.95, 0.8],
                },
            ],
            other => {
                return Err(Error::input(format!(
                    "unknown transfer-function preset '{other}' (expected rings or ramp)"
                )))
            }
        };
        TransferFunction::new(points, window)
    }

    /// The control points.
    pub fn points(&self) -> &[ControlPoint] {
        &self.points
    }

    /// The colour and opacity at x in [0, 1] across the window, linear between points.
    pub fn evaluate(&self, x: f32) -> [f32; 4] {
        let pts = &self.points;
        let first = pts[0];
        let last = pts[pts.len() - 1];
        if x <= first.x {
            return first.rgba;
        }
        if x >= last.x {
            return last.rgba;
        }
        let i = pts.partition_point(|p| p.x <= x); // pts[i - 1].x <= x < pts[i].x
        let (a, b) = (pts[i - 1], pts[i]);
        let t = (x - a.x) / (b.x - a.x);
        std::array::from_fn(|c| a.rgba[c] + t * (b.rgba[c] - a.rgba[c]))
    }

    /// The table of `TABLE_SIZE` entries, entry i at x = i / (TABLE_SIZE - 1).
    pub fn table(&self) -> Vec<[f32; 4]> {
        (0..TABLE_SIZE)
            .map(|i| self.evaluate(i as f32 / (TABLE_SIZE - 1) as f32))
            .collect()
    }

    /// The table with opacities pre-corrected for N samples per voxel length,
    /// `1 - (1 - a)^(1/N)` (in f64, rounded once): the `table` method. N = 1 is
    /// the plain table.
    pub fn corrected_table(&self, oversample: u32) -> Vec<[f32; 4]> {
        let mut table = self.table();
        if oversample > 1 {
            let inv_n = 1.0 / oversample as f64;
            for entry in &mut table {
                entry[3] = (1.0 - (1.0 - entry[3] as f64).powf(inv_n)) as f32;
            }
        }
        table
    }
}

/// A value that can be interpolated linearly.
trait Lerp: Copy {
    fn lerp(self, to: Self, t: f32) -> Self;
}

impl Lerp for f32 {
    fn lerp(self, to: f32, t: f32) -> f32 {
        self + t * (to - self)
    }
}

impl Lerp for [f32; 3] {
    fn lerp(self, to: Self, t: f32) -> Self {
        std::array::from_fn(|c| self[c].lerp(to[c], t))
    }
}

/// The piecewise-linear function through `points` just left of x.
fn left_limit<T: Lerp>(points: &[(f32, T)], x: f32) -> T {
    let j = points.partition_point(|p| p.0 < x); // first point at or after x
    match j {
        0 => points[0].1,
        j if j == points.len() => points[j - 1].1,
        j => segment(points[j - 1], points[j], x),
    }
}

/// The piecewise-linear function through `points` just right of x.
fn right_limit<T: Lerp>(points: &[(f32, T)], x: f32) -> T {
    let j = points.partition_point(|p| p.0 <= x); // first point after x
    match j {
        0 => points[0].1,
        j if j == points.len() => points[j - 1].1,
        j => segment(points[j - 1], points[j], x),
    }
}

fn segment<T: Lerp>(a: (f32, T), b: (f32, T), x: f32) -> T {
    a.1.lerp(b.1, (x - a.0) / (b.0 - a.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_between_points_and_clamps_outside() {
        let tf = TransferFunction::new(
            TransferFunction::parse_points("0.2:0,0,0,0; 0.6:1,0.5,0,0.8").unwrap(),
            [0.0, 1.0],
        )
        .unwrap();
        assert_eq!(tf.evaluate(0.0), [0.0; 4]);
        assert_eq!(tf.evaluate(1.0), [1.0, 0.5, 0.0, 0.8]);
        let mid = tf.evaluate(0.4);
        assert!((mid[3] - 0.4).abs() < 1e-6 && (mid[0] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn corrected_table_composes_back_to_the_plain_one() {
        let tf = TransferFunction::preset("rings", [0.0, 1.0]).unwrap();
        let plain = tf.table();
        let corrected = tf.corrected_table(4);
        for (p, c) in plain.iter().zip(&corrected) {
            let back = 1.0 - (1.0 - c[3] as f64).powi(4);
            assert!((back - p[3] as f64).abs() < 1e-6);
        }
        assert_eq!(tf.corrected_table(1), plain);
    }

    #[test]
    fn separate_channels_merge_exactly() {
        let colors = [(0.0, [1.0, 0.0, 0.0]), (1.0, [0.0, 0.0, 1.0])];
        // A step at 0.5: transparent below, 0.8 above.
        let opacities = [(0.0, 0.0), (0.5, 0.0), (0.5, 0.8), (1.0, 0.8)];
        let tf = TransferFunction::from_channels(&colors, &opacities, [0.0, 1.0]).unwrap();
        for (x, rgba) in [
            (0.25, [0.75, 0.0, 0.25, 0.0]),
            (0.75, [0.25, 0.0, 0.75, 0.8]),
            (0.5, [0.5, 0.0, 0.5, 0.8]),
        ] {
            let got = tf.evaluate(x);
            assert!(
                (0..4).all(|c| (got[c] - rgba[c]).abs() < 1e-6),
                "{x}: {got:?}"
            );
        }
        assert_eq!(tf.points().len(), 4); // 0, 0.5 (left and right), 1
        assert!(TransferFunction::from_channels(&colors, &[], [0.0, 1.0]).is_err());
        let unsorted = [(0.5, 0.0), (0.2, 1.0)];
        assert!(TransferFunction::from_channels(&colors, &unsorted, [0.0, 1.0]).is_err());
    }

    #[test]
    fn rejects_bad_points() {
        assert!(TransferFunction::parse_points("0.5:1,1,1").is_err());
        assert!(TransferFunction::parse_points("x:1,1,1,1").is_err());
        let unsorted = TransferFunction::parse_points("0.5:0,0,0,0;0.2:0,0,0,0").unwrap();
        assert!(TransferFunction::new(unsorted, [0.0, 1.0]).is_err());
        let ok = TransferFunction::parse_points("0:0,0,0,0").unwrap();
        assert!(TransferFunction::new(ok.clone(), [1.0, 1.0]).is_err());
        assert!(TransferFunction::new(ok, [0.0, f64::NAN]).is_err());
    }
}

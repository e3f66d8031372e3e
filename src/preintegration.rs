//! Pre-integrated transfer functions (Engel, Kraus and Ertl 2001): the
//! `preintegrated` correction composites each interval between two
//! consecutive samples, one sample step d0/N long, from a 2D table over its
//! front and back table coordinates, instead of compositing the samples.
//!
//! Entry (front i, back j) is the interval along which the table coordinate
//! runs linearly from entry i to entry j, integrated in the emission-absorption
//! model the converged reference converges to: the transfer function's
//! opacity `a` (for one voxel length d0, linear between table entries) is an
//! extinction of `-ln(1 - a)` per voxel length, and the colour `c` is emitted
//! in proportion to it. The entry holds the interval's opacity
//! `1 - exp(-tau)` and its premultiplied colour, the integral of `c` times the
//! extinction times the transmittance from the interval's front.
//!
//! The table is built in O(n^2) for n entries, not the O(n^3) of integrating
//! every entry on its own. An interval between entries i and j = i ± m runs
//! over the m pieces between consecutive entries, each 1/m of the interval
//! long; a piece's opacity is exact (the mean of `-ln(1 - a)` over a linear
//! `a` has a closed form), and its colour exact for a uniform extinction of
//! that mean along it (`Piece::linear`). For each m the intervals are the windows of m consecutive pieces,
//! composited front to back; `windows` composites all of them in O(n) from
//! prefix and suffix composites within blocks of m pieces (no division, so
//! transmittances near 0 stay exact). Everything is in f64, rounded once.
//!
//! The ray caster (shaders/raycast.comp, `march` with PREINTEGRATED, and its
//! CPU port) looks the table up bilinearly at the two samples' table
//! coordinates (`interval_at`). The table has the transfer-function table's
//! resolution (`transfer::TABLE_SIZE` entries per axis), so that an interval
//! between two samples of an empty brick or clear cell looks up only entries
//! whose 1D entries are transparent (src/skip): empty-space skipping stays
//! exact.

use rayon::prelude::*;

use crate::transfer::TABLE_SIZE;

/// Entries per axis of the interval table: the transfer-function table's.
pub const INTERVAL_TABLE_SIZE: usize = TABLE_SIZE;

/// A pre-integrated interval table for one transfer-function table and N.
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalTable {
    size: usize,
    /// Row `back`, column `front`: premultiplied red, green, blue, opacity.
    entries: Vec<[f32; 4]>,
}

/// Table entries: premultiplied red, green, blue, opacity.
type Entries = Vec<[f32; 4]>;

/// One piece of an interval (or a run of them): its premultiplied colour
/// and its transmittance.
#[derive(Debug, Clone, Copy)]
struct Piece {
    colour: [f64; 3],
    transmittance: f64,
}

impl Piece {
    const CLEAR: Piece = Piece {
        colour: [0.0; 3],
        transmittance: 1.0,
    };

    /// `self` in front of `behind`: what `behind` emits is seen through `self`.
    fn over(self, behind: Piece) -> Piece {
        Piece {
            colour: std::array::from_fn(|c| self.colour[c] + self.transmittance * behind.colour[c]),
            transmittance: self.transmittance * behind.transmittance,
        }
    }

    /// A homogeneous stretch of `colour` and optical depth `depth`.
    fn homogeneous(colour: [f64; 3], depth: f64) -> Piece {
        Piece::linear(colour, colour, depth)
    }

    /// A stretch of uniform extinction, optical depth `depth`, whose colour
    /// runs linearly from `front` to `back`: it emits
    /// `front * opacity + (back - front) * w`, w the integral of
    /// `u depth exp(-u depth)` over u in [0, 1], so that a stretch opaque
    /// within a fraction of its length shows the colour at its front.
    fn linear(front: [f64; 3], back: [f64; 3], depth: f64) -> Piece {
        let opacity = -(-depth).exp_m1(); // 1 - exp(-depth), exact for small depths
        let w = if depth == f64::INFINITY {
            0.0
        } else if depth < 1e-3 {
            // 1 - exp(-d) (1 + d) cancels here; its series, to d^4 / 30.
            depth * (0.5 - depth * (1.0 / 3.0 - depth / 8.0))
        } else {
            (opacity - depth * (1.0 - opacity)) / depth
        };
        Piece {
            colour: std::array::from_fn(|c| front[c] * opacity + (back[c] - front[c]) * w),
            transmittance: 1.0 - opacity,
        }
    }

    fn entry(self) -> [f32; 4] {
        let [r, g, b] = self.colour;
        [r, g, b, 1.0 - self.transmittance].map(|v| v as f32)
    }
}

/// The mean extinction per voxel length, `-ln(1 - a)`, over a piece along
/// which the opacity runs linearly from `a0` to `a1` (infinite where both
/// are 1; finite where one is, the logarithm's singularity being integrable).
pub fn mean_extinction(a0: f64, a1: f64) -> f64 {
    let (u0, u1) = (1.0 - a0, 1.0 - a1);
    let (mean, half_width) = (0.5 * (u0 + u1), 0.5 * (u1 - u0).abs());
    if mean == 0.0 {
        return f64::INFINITY;
    }
    if half_width <= 1e-3 * mean {
        // The difference quotient below cancels here; its series is exact to
        // (h / u)^4 / 20 < 1e-13.
        let r = half_width / mean;
        return -mean.ln() + r * r / 6.0;
    }
    // The mean of -ln u over [u0, u1]: -(F(u1) - F(u0)) / (u1 - u0), F = u ln u - u.
    let antiderivative = |u: f64| if u == 0.0 { 0.0 } else { u * u.ln() - u };
    -(antiderivative(u1) - antiderivative(u0)) / (u1 - u0)
}

/// Calls `visit(start, run)`, in order of `start`, with the composite, front
/// to back, of every run of `m` consecutive pieces (`start` its first): from
/// the composites of
/// each block of m pieces' suffixes and prefixes, two per run (van Herk /
/// Gil-Werman), so O(pieces) for any m.
fn windows(pieces: &[Piece], m: usize, mut visit: impl FnMut(usize, Piece)) {
    let count = pieces.len();
    let mut suffix = vec![Piece::CLEAR; count];
    let mut prefix = vec![Piece::CLEAR; count];
    for block in (0..count).step_by(m) {
        let end = (block + m).min(count);
        let mut behind = Piece::CLEAR;
        for k in (block..end).rev() {
            behind = pieces[k].over(behind);
            suffix[k] = behind;
        }
        let mut front = Piece::CLEAR;
        for k in block..end {
            front = front.over(pieces[k]);
            prefix[k] = front;
        }
    }
    for start in 0..=count - m {
        let run = match start % m {
            0 => suffix[start], // the whole block
            _ => suffix[start].over(prefix[start + m - 1]),
        };
        visit(start, run);
    }
}

impl IntervalTable {
    /// The interval table of a transfer-function `table` (at least 2
    /// entries, opacities for one voxel length) for intervals of 1/N voxel
    /// length.
    pub fn new(table: &[[f32; 4]], oversample: u32) -> IntervalTable {
        let size = table.len();
        assert!(
            size >= 2 && oversample >= 1,
            "a table of 2 entries or more, N >= 1"
        );
        let length = 1.0 / oversample as f64; // voxel lengths per interval
        let opacity = |i: usize| table[i][3] as f64;
        let colour = |i: usize| -> [f64; 3] { std::array::from_fn(|c| table[i][c] as f64) };
        let mut entries = vec![[0.0f32; 4]; size * size];
        let index = |front: usize, back: usize| back * size + front;
        // Equal front and back: a homogeneous interval (the `table` method's
        // corrected opacity).
        for i in 0..size {
            let depth = length * mean_extinction(opacity(i), opacity(i));
            entries[index(i, i)] = Piece::homogeneous(colour(i), depth).entry();
        }
        // Piece k runs from entry k to entry k + 1.
        let extinction: Vec<f64> = (0..size - 1)
            .map(|k| mean_extinction(opacity(k), opacity(k + 1)))
            .collect();
        // Per m, in parallel: the rising intervals from i to i + m, and the
        // falling ones from i + m to i, which meet the same pieces in the
        // other order, each from its other end.
        let runs: Vec<(Entries, Entries)> = (1..size)
            .into_par_iter()
            .map(|m| {
                // Each of an interval's m pieces is 1/m of it.
                let piece_length = length / m as f64;
                let piece = |k: usize, front: usize, back: usize| {
                    Piece::linear(colour(front), colour(back), piece_length * extinction[k])
                };
                let up: Vec<Piece> = (0..size - 1).map(|k| piece(k, k, k + 1)).collect();
                let down: Vec<Piece> = (0..size - 1).rev().map(|k| piece(k, k + 1, k)).collect();
                let (mut rising, mut falling) = (Vec::new(), Vec::new());
                windows(&up, m, |_, run| rising.push(run.entry()));
                windows(&down, m, |_, run| falling.push(run.entry()));
                (rising, falling)
            })
            .collect();
        for (m, (rising, falling)) in (1..size).zip(runs) {
            for (i, entry) in rising.into_iter().enumerate() {
                entries[index(i, i + m)] = entry;
            }
            for (r, entry) in falling.into_iter().enumerate() {
                let front = size - 1 - r;
                entries[index(front, front - m)] = entry;
            }
        }
        IntervalTable { size, entries }
    }

    /// Entries per axis.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The entries, row `back`, column `front` (as the 2D image holds them):
    /// premultiplied red, green, blue, opacity.
    pub fn entries(&self) -> &[[f32; 4]] {
        &self.entries
    }

    /// The interval from entry `front` to entry `back`.
    pub fn entry(&self, front: usize, back: usize) -> [f32; 4] {
        self.entries[back * self.size + front]
    }

    /// The table bilinearly at table coordinates (front, back), each in
    /// [0, size - 1], in f64: what the ray caster's `interval_at` computes,
    /// for measuring the table's resolution.
    pub fn lookup(&self, front: f64, back: f64) -> [f64; 4] {
        let last = self.size - 1;
        let split = |x: f64| {
            let i = (x.max(0.0) as usize).min(last - 1);
            (i, x - i as f64)
        };
        let ((i, fi), (j, fj)) = (split(front), split(back));
        let at = |i: usize, j: usize, c: usize| self.entry(i, j)[c] as f64;
        std::array::from_fn(|c| {
            let lo = at(i, j, c) + fi * (at(i + 1, j, c) - at(i, j, c));
            let hi = at(i, j + 1, c) + fi * (at(i + 1, j + 1, c) - at(i, j + 1, c));
            lo + fj * (hi - lo)
        })
    }
}

/// The interval from table coordinate `front` to `back` of a `table`
/// (opacities per voxel length), 1/N voxel length long, integrated directly
/// with `steps` midpoint steps of the emission-absorption model: the
/// reference the tests and `resolution_error` hold the table to.
pub fn integrate_interval(
    table: &[[f32; 4]],
    oversample: u32,
    front: f64,
    back: f64,
    steps: usize,
) -> [f64; 4] {
    let last = (table.len() - 1) as f64;
    let at = |x: f64| -> [f64; 4] {
        let x = x.clamp(0.0, last);
        let i = (x as usize).min(table.len() - 2);
        let f = x - i as f64;
        std::array::from_fn(|c| table[i][c] as f64 + f * (table[i + 1][c] - table[i][c]) as f64)
    };
    let step = 1.0 / (oversample as f64 * steps as f64);
    let mut total = Piece::CLEAR;
    for s in 0..steps {
        let x = front + (back - front) * (s as f64 + 0.5) / steps as f64;
        let rgba = at(x);
        let depth = step * -(-rgba[3]).ln_1p();
        total = total.over(Piece::homogeneous([rgba[0], rgba[1], rgba[2]], depth));
    }
    let [r, g, b] = total.colour;
    [r, g, b, 1.0 - total.transmittance]
}

/// How far the table's bilinear look-up lies from the interval itself: the
/// largest and the root-mean-square difference over all channels of
/// `samples` random (front, back) coordinate pairs, against a table of
/// `refinement` times the resolution (the transfer function is linear
/// between entries, so the finer table holds the same function), looked up
/// at the same coordinates.
pub fn resolution_error(
    table: &[[f32; 4]],
    oversample: u32,
    refinement: usize,
    samples: usize,
) -> (f64, f64) {
    let coarse = IntervalTable::new(table, oversample);
    let last = (table.len() - 1) as f64;
    let fine_entries: Vec<[f32; 4]> = (0..=(table.len() - 1) * refinement)
        .map(|k| {
            let x = k as f64 / refinement as f64;
            let i = (x as usize).min(table.len() - 2);
            let f = x - i as f64;
            std::array::from_fn(|c| {
                (table[i][c] as f64 + f * (table[i + 1][c] - table[i][c]) as f64) as f32
            })
        })
        .collect();
    let fine = IntervalTable::new(&fine_entries, oversample);
    // A fixed linear congruential sequence: the same pairs every run.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut max, mut squares) = (0.0f64, 0.0);
    for _ in 0..samples {
        let (front, back) = (uniform() * last, uniform() * last);
        let a = coarse.lookup(front, back);
        let b = fine.lookup(front * refinement as f64, back * refinement as f64);
        for c in 0..4 {
            let d = (a[c] - b[c]).abs();
            max = max.max(d);
            squares += d * d;
        }
    }
    (max, (squares / (4 * samples) as f64).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::TransferFunction;

    fn ramp() -> Vec<[f32; 4]> {
        TransferFunction::preset("ramp", [0.0, 1.0])
            .unwrap()
            .table()
    }

    fn close(a: [f64; 4], b: [f64; 4], tolerance: f64) -> bool {
        (0..4).all(|c| (a[c] - b[c]).abs() <= tolerance)
    }

    #[test]
    fn extinction_means_match_their_series_and_the_singularity() {
        // Constant opacity: -ln(1 - a) itself.
        assert!((mean_extinction(0.5, 0.5) - 2f64.ln()).abs() < 1e-15);
        // Either side of the series' threshold agrees.
        let a = 0.3;
        for width in [0.9e-3, 1.1e-3] {
            let b = 1.0 - (1.0 - a) * (1.0 + 2.0 * width);
            let numeric: f64 = (0..10_000)
                .map(|s| -(1.0 - (a + (b - a) * (s as f64 + 0.5) / 10_000.0)).ln())
                .sum::<f64>()
                / 10_000.0;
            assert!((mean_extinction(a, b) - numeric).abs() < 1e-9, "{width}");
        }
        // Opacity 1 at one end: the integral of -ln u over [0, 1] is 1.
        assert!((mean_extinction(0.0, 1.0) - 1.0).abs() < 1e-15);
        assert!((mean_extinction(1.0, 0.0) - 1.0).abs() < 1e-15);
        assert_eq!(mean_extinction(1.0, 1.0), f64::INFINITY);
    }

    #[test]
    fn the_diagonal_is_the_corrected_table() {
        let tf = TransferFunction::preset("ramp", [0.0, 1.0]).unwrap();
        let corrected = tf.corrected_table(5);
        let intervals = IntervalTable::new(&tf.table(), 5);
        for (i, entry) in corrected.iter().enumerate() {
            let got = intervals.entry(i, i);
            assert!((got[3] - entry[3]).abs() <= 1e-7, "{i}: {got:?} {entry:?}");
            for c in 0..3 {
                assert!((got[c] - entry[c] * entry[3]).abs() <= 1e-7, "{i}");
            }
        }
    }

    /// Every entry against direct integration, for tables with steep ramps
    /// and opacity 1 inside an interval, rising and falling.
    #[test]
    fn entries_are_the_integrated_intervals() {
        let steep = TransferFunction::new(
            TransferFunction::parse_points(
                "0:0,0,0,0; 0.4:0,0,1,0; 0.41:1,0.5,0,1; 0.7:1,1,1,1; 0.71:0,1,0,0.2; 1:1,1,0,0.5",
            )
            .unwrap(),
            [0.0, 1.0],
        )
        .unwrap()
        .table();
        // Ramp: f32 rounding (the entries are within 1.2e-7). The steep
        // ramps change colour by 0.1 per entry, and where the opacity runs up
        // to 1 within a piece its extinction is far from uniform (the log
        // singularity puts the emission at the piece's back, the model
        // nearer its front): 2.0e-3 at N = 1, 4.0e-4 at N = 8, worst at
        // 410 -> 420.
        for (table, oversample, tolerance) in [
            (ramp(), 1, 2e-7),
            (ramp(), 5, 2e-7),
            (steep.clone(), 1, 2.5e-3),
            (steep, 8, 5e-4),
        ] {
            let intervals = IntervalTable::new(&table, oversample);
            let last = table.len() - 1;
            for (front, back) in [
                (0, last),
                (last, 0),
                (100, 900),
                (900, 100),
                (410, 420),
                (419, 408),
                (700, 730),
                (730, 700),
                (5, 6),
                (500, 500),
            ] {
                let want =
                    integrate_interval(&table, oversample, front as f64, back as f64, 20_000);
                let got = intervals.entry(front, back).map(|v| v as f64);
                // A piece takes a uniform extinction: a colour error of the
                // order of the colour's change over a piece times the change
                // of its extinction's share.
                assert!(
                    close(got, want, tolerance),
                    "N {oversample}, {front} -> {back}: {got:?} vs {want:?}"
                );
            }
        }
    }

    #[test]
    fn opaque_intervals_are_opaque_and_clear_ones_clear() {
        let mut table = vec![[0.0f32; 4]; 16];
        for entry in &mut table[8..] {
            *entry = [1.0, 0.5, 0.25, 1.0];
        }
        let intervals = IntervalTable::new(&table, 16);
        assert_eq!(intervals.entry(10, 12), [1.0, 0.5, 0.25, 1.0]);
        assert_eq!(intervals.entry(0, 7), [0.0; 4]);
        assert_eq!(intervals.entry(7, 0), [0.0; 4]);
        // Into the opaque part: the front's colour, opaque; out of it, its first piece's.
        assert_eq!(intervals.entry(0, 15)[3], 1.0);
        assert_eq!(intervals.entry(15, 0), [1.0, 0.5, 0.25, 1.0]);
        assert!(intervals.entries().iter().flatten().all(|v| v.is_finite()));
    }

    #[test]
    fn a_finer_table_differs_little_between_entries() {
        let (max, rms) = resolution_error(&ramp(), 5, 4, 2000);
        assert!(max < 1e-4 && rms < 1e-5, "{max} {rms}");
    }
}

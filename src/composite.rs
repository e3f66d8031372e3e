//! Sort-last compositing of frame states (premultiplied colour, opacity and
//! samples per pixel, before the background): the over operator, and the
//! schedule of binary swap, by which K processes that each rendered one
//! layer of the image composite it in log2 K rounds.

use crate::gpu::bricked::FrameState;
use crate::{Error, Result};

/// `front` over `back`, pixel by pixel: what a ray that left `front`'s
/// layer with its colour and opacity gathers behind it (the shader's
/// compositing step, a layer at a time); samples add.
pub fn over(front: &FrameState, back: &FrameState) -> Result<FrameState> {
    if front.pixels.len() != back.pixels.len()
        || front.sample_counts.len() != back.sample_counts.len()
    {
        return Err(Error::input(format!(
            "layers of {} and {} pixels",
            front.pixels.len(),
            back.pixels.len()
        )));
    }
    let pixels = front.pixels.iter().zip(&back.pixels);
    Ok(FrameState {
        pixels: pixels
            .map(|(f, b)| {
                let rest = 1.0 - f[3];
                std::array::from_fn(|c| f[c] + rest * b[c])
            })
            .collect(),
        sample_counts: front
            .sample_counts
            .iter()
            .zip(&back.sample_counts)
            .map(|(f, b)| f + b)
            .collect(),
    })
}

/// Rows `rows` of a state that holds rows `held` of a `width`-pixel image.
pub fn rows_of(state: &FrameState, width: u32, held: [u32; 2], rows: [u32; 2]) -> FrameState {
    assert!(held[0] <= rows[0] && rows[0] <= rows[1] && rows[1] <= held[1]);
    let at = |row: u32| ((row - held[0]) * width) as usize;
    let range = at(rows[0])..at(rows[1]);
    FrameState {
        pixels: state.pixels[range.clone()].to_vec(),
        sample_counts: state.sample_counts[range].to_vec(),
    }
}

/// One round of binary swap for one process: it trades rows `give` of its
/// layer for `partner`'s rows `keep`, and composites those.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SwapRound {
    /// The process it trades with: its number with one bit flipped.
    pub partner: usize,
    /// The rows it keeps and composites.
    pub keep: [u32; 2],
    /// The rows it sends.
    pub give: [u32; 2],
}

/// Binary swap's rounds for process `rank` of `ranks` (a power of two)
/// over an image of `height` rows. Round i pairs processes whose numbers
/// differ in bit i: after rounds 0..i each holds the composite of the 2^i
/// processes that share its higher bits, over the rows its lower bits chose
/// (the process with the bit clear keeps the upper half). With regions
/// numbered as `Partition::in_regions` numbers them, those 2^i processes
/// hold one subtree of regions, so every round composites two neighbours
/// in the visibility order.
pub fn binary_swap_rounds(rank: usize, ranks: usize, height: u32) -> Result<Vec<SwapRound>> {
    if !ranks.is_power_of_two() || rank >= ranks {
        return Err(Error::input(format!(
            "binary swap takes a power of two processes, not {ranks}"
        )));
    }
    let mut rows = [0, height];
    let mut rounds = Vec::new();
    let mut bit = 1;
    while bit < ranks {
        let middle = rows[0] + (rows[1] - rows[0]) / 2;
        let (upper, lower) = ([rows[0], middle], [middle, rows[1]]);
        let (keep, give) = match rank & bit {
            0 => (upper, lower),
            _ => (lower, upper),
        };
        rounds.push(SwapRound {
            partner: rank ^ bit,
            keep,
            give,
        });
        rows = keep;
        bit <<= 1;
    }
    Ok(rounds)
}

/// The rows process `rank` holds after binary swap's last round (all of
/// them for one process).
pub fn binary_swap_rows(rank: usize, ranks: usize, height: u32) -> Result<[u32; 2]> {
    let rounds = binary_swap_rounds(rank, ranks, height)?;
    Ok(rounds.last().map_or([0, height], |round| round.keep))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A layer as a ray builds it: `samples` premultiplied samples composited
    /// front to back, the same opacity and colour recipe per pixel.
    fn layer(seed: u32, pixels: usize, samples: u32) -> FrameState {
        let mut state = FrameState {
            pixels: vec![[0.0; 4]; pixels],
            sample_counts: vec![samples; pixels],
        };
        for (p, px) in state.pixels.iter_mut().enumerate() {
            for s in 0..samples {
                let h = (seed * 7919 + p as u32 * 104_729 + s * 13) % 1000;
                let a = h as f32 / 4000.0;
                let rest = 1.0 - px[3];
                let sample = [0.2 * a, 0.5 * a, 0.8 * a, a];
                for (channel, value) in px.iter_mut().zip(sample) {
                    *channel += rest * value;
                }
            }
        }
        state
    }

    /// Binary swap in memory over K layers whose front-to-back order is a
    /// permutation of the processes that keeps subtrees together: every row
    /// ends with one process, and the image equals the layers composited
    /// one after another in that order within 1e-6.
    #[test]
    fn binary_swap_composites_every_layer_in_visibility_order() {
        let (width, height) = (5u32, 13u32);
        let pixels = (width * height) as usize;
        for (ranks, order) in [
            (2, vec![1, 0]),
            (4, vec![2, 3, 1, 0]),
            (8, vec![5, 4, 7, 6, 0, 1, 3, 2]),
        ] {
            let position = |r: usize| order.iter().position(|&x| x == r).unwrap();
            let layers: Vec<FrameState> = (0..ranks).map(|r| layer(r as u32, pixels, 9)).collect();
            let mut sequential = layers[order[0]].clone();
            for &r in &order[1..] {
                sequential = over(&sequential, &layers[r]).unwrap();
            }
            // Every process's state and rows, round by round.
            let mut held: Vec<(FrameState, [u32; 2])> =
                layers.iter().map(|l| (l.clone(), [0, height])).collect();
            let schedules: Vec<Vec<SwapRound>> = (0..ranks)
                .map(|r| binary_swap_rounds(r, ranks, height).unwrap())
                .collect();
            for round in 0..ranks.trailing_zeros() as usize {
                let before = held.clone();
                for (r, schedule) in schedules.iter().enumerate() {
                    let SwapRound { partner, keep, .. } = schedule[round];
                    let (mine, rows) = &before[r];
                    let (theirs, their_rows) = &before[partner];
                    assert_eq!(rows, their_rows);
                    let mine = rows_of(mine, width, *rows, keep);
                    let theirs = rows_of(theirs, width, *rows, keep);
                    let state = match position(r) < position(partner) {
                        true => over(&mine, &theirs),
                        false => over(&theirs, &mine),
                    };
                    held[r] = (state.unwrap(), keep);
                }
            }
            let mut covered = vec![0; height as usize];
            let mut worst = 0f32;
            for (r, (state, rows)) in held.iter().enumerate() {
                assert_eq!(*rows, binary_swap_rows(r, ranks, height).unwrap());
                let expected = rows_of(&sequential, width, [0, height], *rows);
                assert_eq!(state.sample_counts, expected.sample_counts);
                for (a, b) in state
                    .pixels
                    .iter()
                    .flatten()
                    .zip(expected.pixels.iter().flatten())
                {
                    worst = worst.max((a - b).abs());
                }
                for row in rows[0]..rows[1] {
                    covered[row as usize] += 1;
                }
            }
            assert!(covered.iter().all(|&c| c == 1), "{covered:?}");
            assert!(worst <= 1e-6, "{ranks} processes: {worst}");
        }
    }

    #[test]
    fn binary_swap_needs_a_power_of_two() {
        assert!(binary_swap_rounds(0, 3, 10).is_err());
        assert_eq!(binary_swap_rounds(0, 1, 10).unwrap(), vec![]);
    }
}

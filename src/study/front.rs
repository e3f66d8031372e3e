//! The study's Pareto front: for each frame time, the most accurate method
//! found. A (method, N) is on it when no other point measured is at least as
//! fast and at least as accurate, and better in one of the two; errors
//! within `ERROR_RESOLUTION` of each other count as one accuracy.

use serde::Serialize;

use super::plot::Series;

/// Errors that differ by less than this share count as equal: methods that
/// compute the same image in different ways (`pow` per sample, `table`
/// baked) differ by about 1e-6 of their RMSE in f32, and a front that
/// took such a difference for more accuracy would pay the slower method's
/// time for nothing. The reports print RMSE to three digits.
pub const ERROR_RESOLUTION: f64 = 0.01;

/// A point of the front.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrontPoint {
    /// The method, as the trade plot names it.
    pub method: String,
    /// N.
    pub oversample: u32,
    /// Median GPU time per frame, ms.
    pub median_ms: f64,
    /// RMSE against the converged reference.
    pub rmse: f64,
}

/// The front of `series` (the trade plot's points), fastest first: each
/// point more accurate than every faster one by at least `ERROR_RESOLUTION`.
pub fn pareto_front(series: &[Series]) -> Vec<FrontPoint> {
    let mut points: Vec<FrontPoint> = series
        .iter()
        .flat_map(|(method, points)| {
            points
                .iter()
                .map(move |&(median_ms, rmse, oversample)| FrontPoint {
                    method: method.clone(),
                    oversample,
                    median_ms,
                    rmse,
                })
        })
        .filter(|p| p.median_ms.is_finite() && p.rmse.is_finite())
        .collect();
    // By time, then error: a point ties a faster one only where it is
    // slower or as fast and no more accurate, so it is dominated.
    points.sort_by(|a, b| {
        a.median_ms
            .total_cmp(&b.median_ms)
            .then(a.rmse.total_cmp(&b.rmse))
    });
    let mut best = f64::INFINITY;
    points
        .into_iter()
        .filter(|p| {
            let better = p.rmse < best * (1.0 - ERROR_RESOLUTION);
            if better {
                best = p.rmse;
            }
            better
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series() -> Vec<Series> {
        vec![
            ("none".into(), vec![(10.0, 0.10, 1), (20.0, 0.10, 5)]),
            (
                "table".into(),
                vec![(10.0, 0.10, 1), (20.5, 0.003, 5), (40.0, 0.001, 16)],
            ),
            // pow: table's images to f32 rounding, slower.
            (
                "pow".into(),
                vec![
                    (12.0, 0.10, 1),
                    (22.0, 0.002_999_99, 5),
                    (45.0, 0.000_999_99, 16),
                ],
            ),
            ("polyfit".into(), vec![(9.0, 0.12, 1), (19.0, 0.02, 5)]),
        ]
    }

    #[test]
    fn the_front_keeps_each_point_no_other_beats() {
        let front = pareto_front(&series());
        let named: Vec<(&str, u32)> = front
            .iter()
            .map(|p| (p.method.as_str(), p.oversample))
            .collect();
        assert_eq!(
            named,
            [
                ("polyfit", 1),
                ("none", 1),
                ("polyfit", 5),
                ("table", 5),
                ("table", 16)
            ]
        );
        // Fastest first, each clearly more accurate than the one before.
        assert!(front.windows(2).all(|w| w[0].median_ms <= w[1].median_ms
            && w[1].rmse < w[0].rmse * (1.0 - ERROR_RESOLUTION)));
    }

    #[test]
    fn a_tie_keeps_one_point_and_nothing_is_an_empty_front() {
        // none and table at x1 tie in time and error: the first listed stays.
        let front = pareto_front(&series());
        assert_eq!(front.iter().filter(|p| p.median_ms == 10.0).count(), 1);
        assert!(pareto_front(&[]).is_empty());
        let nan: Vec<Series> = vec![("x".into(), vec![(f64::NAN, 0.1, 1)])];
        assert!(pareto_front(&nan).is_empty());
    }
}

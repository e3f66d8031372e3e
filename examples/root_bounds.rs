//! Measures how far the fast roots can lie from the exact ones: the largest
//! |p_fast - p_exact| per N over random segments weighted to the hard cases
//! (near-opaque, mixed 0/1, extremes), in f64. The property tests' bound
//! (tests/integration/properties.rs, FAST_ROOT_BOUND) comes from this run:
//!
//!     cargo run --release --example root_bounds

use voxcast::correction::{
    exact_factor, exact_root, polyfit_factor, polyfit_refined_factor, pow_target, pow_target_factor,
};

fn main() {
    let mut seed = 987654321u64;
    let mut uniform = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    println!("largest |p_fast - p_exact| over 200000 segments per N");
    println!(
        "{:>4} {:>9} {:>16} {:>11}",
        "N", "polyfit", "polyfit-refined", "pow-target"
    );
    for n in [2usize, 3, 5, 8, 16, 32, 64] {
        let mut worst = [0.0f64; 3];
        for _ in 0..200_000 {
            let kind = uniform();
            let a: Vec<f64> = (0..n)
                .map(|_| {
                    let r = uniform();
                    if kind < 0.2 {
                        if r < 0.5 {
                            0.0
                        } else {
                            1.0 - uniform() * 1e-3
                        }
                    } else if kind < 0.4 {
                        1.0 - uniform().powi(8)
                    } else if r < 0.1 {
                        0.0
                    } else if r < 0.15 {
                        1.0
                    } else if r < 0.2 {
                        1e-7
                    } else if r < 0.25 {
                        1.0 - 1e-7
                    } else {
                        uniform()
                    }
                })
                .collect();
            let inv_n = 1.0 / n as f64;
            let exact = exact_factor(&a);
            let target = pow_target(&a, inv_n);
            let exact_pow = if target < 1.0 {
                exact_root(&a, target, 1.0 - target)
            } else {
                0.0
            };
            let errors = [
                (polyfit_factor(&a) - exact).abs(),
                (polyfit_refined_factor(&a) - exact).abs(),
                (pow_target_factor(&a, inv_n) - exact_pow).abs(),
            ];
            for (w, e) in worst.iter_mut().zip(errors) {
                *w = w.max(e);
            }
        }
        println!(
            "{n:>4} {:>9.4} {:>16.4} {:>11.4}",
            worst[0], worst[1], worst[2]
        );
    }
}

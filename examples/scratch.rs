use voxcast::correction::{exact_factor, polyfit_factor};
fn main() {
    let mut seed = 12345u64;
    let mut rnd = || { seed ^= seed << 13; seed ^= seed >> 7; seed ^= seed << 17; (seed >> 11) as f64 / (1u64 << 53) as f64 };
    let mut worst = (0.0, vec![]);
    for _ in 0..2_000_000 {
        let n = 2;
        let a: Vec<f32> = (0..n).map(|_| { let r = rnd(); if r < 0.3 { 0.0 } else if r < 0.4 { (rnd()*1e-6) as f32 } else { (rnd() * 0.7) as f32 } }).collect();
        let a64: Vec<f64> = a.iter().map(|&x| x as f64).collect();
        let p32 = exact_factor::<f32>(&a) as f64;
        let p64 = exact_factor::<f64>(&a64);
        let d = (p32 - p64).abs() * a64.iter().cloned().fold(0.0, f64::max);
        if d > worst.0 { worst = (d, a.clone()); println!("{d:e} {a:?} p32={p32} p64={p64} fit={}", polyfit_factor::<f32>(&a)); }
    }
}

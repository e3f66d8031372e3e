//! Writes a large raw uint16 volume for the bricked-render measurement
//! (scripts/big-volume.sh): the Marschner-Lobb signal on SIDE^3 voxels,
//! x fastest, little-endian, a slice at a time (the file may be larger than
//! memory). `cargo run --release --example make_volume -- OUT SIDE`

use std::io::Write;

use rayon::prelude::*;
use voxcast::volume::marschner_lobb_value;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(out), Some(side)) = (args.next(), args.next()) else {
        anyhow::bail!("usage: make_volume OUT SIDE");
    };
    let side: usize = side.parse()?;
    anyhow::ensure!((2..=4096).contains(&side), "SIDE must be in 2..=4096");
    let partial = format!("{out}.partial");
    let mut file = std::io::BufWriter::new(std::fs::File::create(&partial)?);
    let coordinate = |i: usize| 2.0 * i as f64 / (side - 1) as f64 - 1.0;
    for z in 0..side {
        let slice: Vec<u8> = (0..side * side)
            .into_par_iter()
            .flat_map_iter(|i| {
                let v =
                    marschner_lobb_value(coordinate(i % side), coordinate(i / side), coordinate(z));
                ((v.clamp(0.0, 1.0) * 65535.0).round() as u16).to_le_bytes()
            })
            .collect();
        file.write_all(&slice)?;
    }
    file.into_inner()?.sync_all()?;
    std::fs::rename(&partial, &out)?;
    Ok(())
}

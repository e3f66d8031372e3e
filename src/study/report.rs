//! The study's tables (Markdown) and difference images.

use std::fmt::Write;

use crate::image::Image;

/// A heat map of |image - reference| (largest over RGB): black at 0, through
/// red and yellow to white at `full_scale` and above.
pub fn heat_map(image: &Image, reference: &Image, full_scale: f32) -> image::RgbImage {
    let mut out = image::RgbImage::new(image.width, image.height);
    for (pixel, (p, q)) in out
        .pixels_mut()
        .zip(image.pixels.iter().zip(&reference.pixels))
    {
        let d = (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0f32, f32::max);
        let t = (d / full_scale).clamp(0.0, 1.0) * 3.0;
        let channel = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
        *pixel = image::Rgb([channel(t), channel(t - 1.0), channel(t - 2.0)]);
    }
    out
}

/// A Markdown table with a header row; `rows` are already formatted cells.
pub fn write_markdown(out: &mut String, header: &[&str], rows: &[Vec<String>]) {
    let _ = writeln!(out, "| {} |", header.join(" | "));
    let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
    for row in rows {
        let _ = writeln!(out, "| {} |", row.join(" | "));
    }
    let _ = writeln!(out);
}

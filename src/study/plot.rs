//! The trade plot: error against time, one line per method, points labelled with N.

use std::path::Path;

use plotters::prelude::*;

use crate::{Error, Result};

/// Where the plot's font comes from (Debian's fonts-dejavu-core; scripts/setup.sh installs it).
const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// One method's points: (GPU ms, error, N).
pub type Series = (String, Vec<(f64, f64, u32)>);

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::input(format!("drawing the trade plot: {e}"))
}

/// Draws error (log scale) against GPU time per frame to a PNG.
pub fn trade_plot(path: &Path, title: &str, y_label: &str, series: &[Series]) -> Result<()> {
    register_font()?;
    let (width, height) = (1000u32, 700u32);
    let mut buffer = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        let points = series.iter().flat_map(|(_, p)| p.iter());
        let (mut x_max, mut y_min, mut y_max) = (0.0f64, f64::INFINITY, 0.0f64);
        for &(x, y, _) in points {
            x_max = x_max.max(x);
            if y > 0.0 {
                y_min = y_min.min(y);
                y_max = y_max.max(y);
            }
        }
        if !(y_min.is_finite() && y_max > 0.0) {
            return Err(Error::input("the trade plot has no positive error to draw"));
        }
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..x_max * 1.1, (y_min * 0.5..y_max * 2.0).log_scale())
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("GPU time per frame (ms, median)")
            .y_desc(y_label)
            .y_label_formatter(&|y| format!("{y:.0e}"))
            .draw()
            .map_err(plot_error)?;
        for (i, (name, pts)) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let visible: Vec<(f64, f64, u32)> = pts.iter().copied().filter(|p| p.1 > 0.0).collect();
            chart
                .draw_series(LineSeries::new(
                    visible.iter().map(|&(x, y, _)| (x, y)),
                    color.stroke_width(2),
                ))
                .map_err(plot_error)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            chart
                .draw_series(visible.iter().map(|&(x, y, n)| {
                    EmptyElement::at((x, y))
                        + Circle::new((0, 0), 4, color.filled())
                        + Text::new(format!("{n}"), (6, -14), ("sans-serif", 14).into_font())
                }))
                .map_err(plot_error)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    let image = image::RgbImage::from_raw(width, height, buffer).expect("buffer matches the size");
    image.save(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e),
    })
}

/// Registers the TrueType font once (plotters draws text with ab_glyph).
fn register_font() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<std::result::Result<(), String>> =
        std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = std::fs::read(FONT).map_err(|e| {
                format!("{FONT}: {e} (install fonts-dejavu-core; scripts/setup.sh does)")
            })?;
            plotters::style::register_font(
                "sans-serif",
                FontStyle::Normal,
                Box::leak(bytes.into_boxed_slice()),
            )
            .map_err(|_| format!("{FONT} is not a usable TrueType font"))
        })
        .clone()
        .map_err(Error::Input)
}

//! The trade plot: error against time, one line per method, points labelled with N.

use std::path::Path;

use plotters::prelude::*;

use super::FrontPoint;
use crate::{Error, Result};

/// Where the plot's font comes from (Debian's fonts-dejavu-core; scripts/setup.sh installs it).
const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// One method's points: (GPU ms, error, N).
pub type Series = (String, Vec<(f64, f64, u32)>);

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::input(format!("drawing the trade plot: {e}"))
}

/// Draws error (log scale) against GPU time per frame to a PNG, with the
/// Pareto front `front` (`super::pareto_front`) as a thick grey line under
/// the methods' lines.
pub fn trade_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    series: &[Series],
    front: &[FrontPoint],
) -> Result<()> {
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
        let front_color = RGBColor(150, 150, 150).mix(0.6);
        chart
            .draw_series(LineSeries::new(
                front.iter().map(|p| (p.median_ms, p.rmse)),
                front_color.stroke_width(10),
            ))
            .map_err(plot_error)?
            .label("Pareto front")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], front_color.stroke_width(10))
            });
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
    save(path, width, height, buffer)
}

/// Writes an RGB pixel buffer as a PNG.
fn save(path: &Path, width: u32, height: u32, buffer: Vec<u8>) -> Result<()> {
    let image = image::RgbImage::from_raw(width, height, buffer).expect("buffer matches the size");
    image.save(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        cause: std::io::Error::other(e),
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

/// The scaling plot: four log-log panels (time against pixels, N and voxels,
/// device memory against voxels), each with the line a cost proportional to
/// the samples taken would follow through the sweep's first point.
pub fn scaling_plot(path: &Path, title: &str, points: &[super::ScalingPoint]) -> Result<()> {
    register_font()?;
    let (width, height) = (1200u32, 900u32);
    let mut buffer = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        let root = root.titled(title, ("sans-serif", 22)).map_err(plot_error)?;
        let panels = root.split_evenly((2, 2));
        type Axis = fn(&super::ScalingPoint) -> f64;
        let specs: [(&str, &str, &str, Axis, Axis); 4] = [
            (
                "pixels",
                "pixels",
                "ms per frame",
                |p| (p.image_side as f64).powi(2),
                |p| p.median_ms,
            ),
            (
                "oversample",
                "N (samples per voxel)",
                "ms per frame",
                |p| p.oversample as f64,
                |p| p.median_ms,
            ),
            (
                "volume",
                "voxels",
                "ms per frame",
                |p| (p.volume_side as f64).powi(3),
                |p| p.median_ms,
            ),
            (
                "volume",
                "voxels",
                "device MiB (volume)",
                |p| (p.volume_side as f64).powi(3),
                |p| p.volume_bytes as f64 / (1 << 20) as f64,
            ),
        ];
        for (panel, (sweep, x_label, y_label, x_of, y_of)) in panels.iter().zip(specs) {
            let rows: Vec<&super::ScalingPoint> =
                points.iter().filter(|p| p.sweep == sweep).collect();
            if rows.is_empty() {
                continue;
            }
            let memory = y_label.starts_with("device");
            // Proportional to samples (time) through the first point, or to
            // voxels (memory) through the last (small images round up to
            // the device's alignment).
            let first = rows[0];
            let last = rows[rows.len() - 1];
            let linear = |p: &super::ScalingPoint| {
                if memory {
                    y_of(last) * x_of(p) / x_of(last)
                } else {
                    y_of(first) * p.samples as f64 / first.samples.max(1) as f64
                }
            };
            let xs = rows.iter().map(|p| x_of(p));
            let ys = rows.iter().flat_map(|p| [y_of(p), linear(p)]);
            let (x_lo, x_hi) = xs.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
            let (y_lo, y_hi) = ys.fold((f64::INFINITY, 0.0f64), |(a, b), y| (a.min(y), b.max(y)));
            let mut chart = ChartBuilder::on(panel)
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(
                    (x_lo * 0.8..x_hi * 1.25).log_scale(),
                    (y_lo.max(1e-6) * 0.6..y_hi * 1.6).log_scale(),
                )
                .map_err(plot_error)?;
            chart
                .configure_mesh()
                .light_line_style(WHITE)
                .x_labels(6)
                .y_labels(6)
                .x_desc(x_label)
                .y_desc(y_label)
                .x_label_formatter(&|x| format!("{x:.0e}"))
                .y_label_formatter(&|y| format!("{y:.2}"))
                .draw()
                .map_err(plot_error)?;
            let reference = if memory {
                "proportional to voxels"
            } else {
                "proportional to samples"
            };
            chart
                .draw_series(LineSeries::new(
                    rows.iter().map(|p| (x_of(p), linear(p))),
                    BLACK.mix(0.4).stroke_width(1),
                ))
                .map_err(plot_error)?
                .label(reference)
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.4)));
            let color = Palette99::pick(0).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    rows.iter().map(|p| (x_of(p), y_of(p))),
                    color.stroke_width(2),
                ))
                .map_err(plot_error)?
                .label("measured")
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            chart
                .draw_series(
                    rows.iter()
                        .map(|p| Circle::new((x_of(p), y_of(p)), 4, color.filled())),
                )
                .map_err(plot_error)?;
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(plot_error)?;
        }
        root.present().map_err(plot_error)?;
    }
    save(path, width, height, buffer)
}

//! ParaView colour-map presets: the JSON that ParaView's "Export preset"
//! writes (and ships in its presets folder), a list of objects, or one object,
//! with `Name`, `RGBPoints` (x, r, g, b, ...) and optionally `Points` (the
//! opacity function: x, opacity, midpoint, sharpness, ...).
//!
//! ParaView applies a preset to the data range by stretching the preset's
//! `RGBPoints` range over it; voxcast stretches it over the scene's value
//! window, opacity points with the same map. Colours are interpolated in RGB
//! (ParaView may interpolate in Lab or a diverging space: for presets whose
//! `ColorSpace` is not RGB the colours between points differ slightly).
//! Opacity segments with a midpoint other than 0.5 are exact (a breakpoint at
//! the midpoint); a non-zero sharpness is refused rather than approximated.

use std::path::Path;

use serde::Deserialize;

use crate::transfer::{ControlPoint, TransferFunction};
use crate::{Error, Result};

/// The largest preset file voxcast reads (ParaView's whole preset collection
/// is about 1 MB).
pub const MAX_PRESET_FILE_BYTES: u64 = 8 << 20;

/// One preset as ParaView writes it (other keys are ignored).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Preset {
    /// The preset's name.
    #[serde(rename = "Name")]
    pub name: Option<String>,
    /// ParaView's interpolation space (RGB, Lab, Diverging, HSV, ...).
    #[serde(rename = "ColorSpace")]
    pub color_space: Option<String>,
    /// x, r, g, b quadruples.
    #[serde(rename = "RGBPoints")]
    pub rgb_points: Option<Vec<f64>>,
    /// x, opacity, midpoint, sharpness quadruples.
    #[serde(rename = "Points")]
    pub points: Option<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Presets {
    Many(Vec<Preset>),
    One(Preset),
}

/// Reads a preset file; `name` picks one of several (without a name the file
/// must hold exactly one preset with `RGBPoints`; otherwise the error lists them).
pub fn read_preset(path: &Path, name: Option<&str>) -> Result<Preset> {
    let shown = path.display().to_string();
    let io = |source| Error::Io {
        path: shown.clone(),
        cause: source,
    };
    let length = std::fs::metadata(path).map_err(io)?.len();
    if length > MAX_PRESET_FILE_BYTES {
        return Err(Error::input(format!(
            "{shown}: {length} bytes is too large for a ParaView preset (limit {MAX_PRESET_FILE_BYTES})"
        )));
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    parse_preset(&text, name).map_err(|e| Error::input(format!("{shown}: {e}")))
}

/// Parses preset JSON (see `read_preset`).
pub fn parse_preset(text: &str, name: Option<&str>) -> Result<Preset> {
    let presets = match serde_json::from_str::<Presets>(text)
        .map_err(|e| Error::input(format!("not a ParaView preset (JSON with RGBPoints): {e}")))?
    {
        Presets::Many(list) => list,
        Presets::One(one) => vec![one],
    };
    let usable: Vec<Preset> = presets
        .into_iter()
        .filter(|p| p.rgb_points.is_some())
        .collect();
    let names = || -> String {
        usable
            .iter()
            .map(|p| p.name.clone().unwrap_or_else(|| "(unnamed)".into()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match name {
        Some(wanted) => usable
            .iter()
            .find(|p| p.name.as_deref() == Some(wanted))
            .cloned()
            .ok_or_else(|| {
                Error::input(format!(
                    "no preset named '{wanted}' with RGBPoints (the file has: {})",
                    names()
                ))
            }),
        None => match usable.len() {
            0 => Err(Error::input("the file holds no preset with RGBPoints")),
            1 => Ok(usable[0].clone()),
            n => Err(Error::input(format!(
                "the file holds {n} presets: pick one with paraview_name ({})",
                names()
            ))),
        },
    }
}

impl Preset {
    /// The preset as control points over [0, 1]: its `RGBPoints` range
    /// stretched to the unit interval (the window), opacities from `Points`
    /// (opaque everywhere without them, as ParaView's default opacity ramp is
    /// not part of the preset: give `Points` for a useful volume rendering).
    pub fn control_points(&self) -> Result<Vec<ControlPoint>> {
        let rgb = self.rgb_points.as_deref().unwrap_or_default();
        let colors = quadruples(rgb, "RGBPoints")?;
        let (lo, hi) = (colors[0][0], colors[colors.len() - 1][0]);
        if hi <= lo {
            // finite: quadruples checked
            return Err(Error::input(format!(
                "RGBPoints span [{lo}, {hi}]: the range must be positive"
            )));
        }
        let unit = |x: f64| ((x - lo) / (hi - lo)).clamp(0.0, 1.0) as f32;
        let channel = |c: f64, what: &str| -> Result<f32> {
            if (0.0..=1.0).contains(&c) {
                Ok(c as f32)
            } else {
                Err(Error::input(format!("{what} value {c} is outside [0, 1]")))
            }
        };
        let colors = colors
            .iter()
            .map(|q| {
                Ok((
                    unit(q[0]),
                    [
                        channel(q[1], "RGBPoints")?,
                        channel(q[2], "RGBPoints")?,
                        channel(q[3], "RGBPoints")?,
                    ],
                ))
            })
            .collect::<Result<Vec<_>>>()?;
        let opacities = match self.points.as_deref() {
            None => vec![(0.0, 1.0), (1.0, 1.0)],
            Some(points) => {
                let q = quadruples(points, "Points")?;
                let mut out = Vec::new();
                for (i, p) in q.iter().enumerate() {
                    out.push((unit(p[0]), channel(p[1], "Points opacity")?));
                    let (midpoint, sharpness) = (p[2], p[3]);
                    if sharpness != 0.0 {
                        return Err(Error::input(format!(
                            "Points: sharpness {sharpness} at x = {}: voxcast reads linear opacity segments only (sharpness 0)",
                            p[0]
                        )));
                    }
                    if !(midpoint > 0.0 && midpoint < 1.0) {
                        return Err(Error::input(format!(
                            "Points: midpoint {midpoint} at x = {} is outside (0, 1)",
                            p[0]
                        )));
                    }
                    // The segment to the next point reaches the halfway value
                    // at its midpoint: one more breakpoint there.
                    if let Some(next) = q.get(i + 1) {
                        if midpoint != 0.5 {
                            let x = p[0] + midpoint * (next[0] - p[0]);
                            let y = 0.5 * (p[1] + next[1]);
                            out.push((unit(x), channel(y, "Points opacity")?));
                        }
                    }
                }
                out
            }
        };
        Ok(
            TransferFunction::from_channels(&colors, &opacities, [0.0, 1.0])?
                .points()
                .to_vec(),
        )
    }
}

/// Splits a flat list into finite quadruples, at least one.
fn quadruples(values: &[f64], what: &str) -> Result<Vec<[f64; 4]>> {
    if values.is_empty() || values.len() % 4 != 0 {
        return Err(Error::input(format!(
            "{what} holds {} numbers: expected a positive multiple of 4",
            values.len()
        )));
    }
    if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
        return Err(Error::input(format!(
            "{what} holds a non-finite number ({bad})"
        )));
    }
    Ok(values
        .chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    const COOL_WARM: &str = r#"[{"Name": "Cool to Warm", "ColorSpace": "Diverging",
        "RGBPoints": [-1, 0.23, 0.299, 0.754, 1, 0.706, 0.016, 0.15],
        "Points": [-1, 0, 0.5, 0, 0, 0, 0.25, 0, 1, 0.8, 0.5, 0]},
        {"Name": "Gray", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]}]"#;

    #[test]
    fn presets_stretch_over_the_window() {
        let preset = parse_preset(COOL_WARM, Some("Cool to Warm")).unwrap();
        let tf = TransferFunction::new(preset.control_points().unwrap(), [0.0, 200.0]).unwrap();
        // RGBPoints span [-1, 1]: -1 maps to x = 0, 1 to x = 1.
        assert_eq!(&tf.evaluate(0.0)[..3], &[0.23, 0.299, 0.754]);
        assert_eq!(tf.evaluate(1.0), [0.706, 0.016, 0.15, 0.8]);
        // Transparent up to the middle, then 0.4 at a quarter of the way (the midpoint).
        assert_eq!(tf.evaluate(0.5)[3], 0.0);
        assert!((tf.evaluate(0.625)[3] - 0.4).abs() < 1e-6);
    }

    #[test]
    fn preset_errors_name_the_problem() {
        for (text, name, expected) in [
            (
                COOL_WARM,
                None,
                "pick one with paraview_name (Cool to Warm, Gray)",
            ),
            (COOL_WARM, Some("Jet"), "no preset named 'Jet'"),
            ("{\"Name\": \"x\"}", None, "no preset with RGBPoints"),
            ("[1, 2]", None, "not a ParaView preset"),
            (r#"{"RGBPoints": [0, 0, 0]}"#, None, "multiple of 4"),
            (
                r#"{"RGBPoints": [0, 0, 0, 2, 1, 0, 0, 0]}"#,
                None,
                "outside [0, 1]",
            ),
            (
                r#"{"RGBPoints": [1, 0, 0, 0, 1, 0, 0, 0]}"#,
                None,
                "range must be positive",
            ),
            (
                r#"{"RGBPoints": [0, 0, 0, 0, 1, 0, 0, 0], "Points": [0, 0, 0.5, 0.3]}"#,
                None,
                "sharpness",
            ),
        ] {
            let result = parse_preset(text, name).and_then(|p| p.control_points());
            let message = result.unwrap_err().to_string();
            assert!(message.contains(expected), "{text}: {message}");
        }
    }
}

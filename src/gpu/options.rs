//! How to set up the GPU: the device to pick and the validation layer's use.
//! A leaf module: `context` reads these, `Gpu::new` takes them.

use std::time::Duration;

/// Whether to enable the Khronos validation layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Validation {
    /// Enable VK_LAYER_KHRONOS_validation when the layer is installed.
    #[default]
    Auto,
    /// Enable it, or fail with `Error::Unsupported` if it is not installed.
    Required,
    /// Never enable it.
    Off,
}

/// Picks a device instead of the automatic choice.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceSelector {
    /// The device's index in `list_devices()`.
    Index(usize),
    /// The first device whose name contains this, ignoring case.
    Name(String),
}

/// How long the host waits for one submission by default: far beyond any
/// submission voxcast makes (they are sized to tens of milliseconds), short
/// enough that a hung device ends the run.
pub const DEFAULT_FENCE_TIMEOUT: Duration = Duration::from_secs(120);

/// How to set up the GPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GpuOptions {
    /// The device to use; `None` prefers discrete, integrated, virtual, CPU, other.
    pub device: Option<DeviceSelector>,
    /// Validation layer use.
    pub validation: Validation,
    /// The longest wait for one submission; past it the run ends with
    /// `Error::Timeout`, naming the device.
    pub fence_timeout: Duration,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            device: None,
            validation: Validation::Auto,
            fence_timeout: DEFAULT_FENCE_TIMEOUT,
        }
    }
}

impl GpuOptions {
    /// Automatic device choice; validation from `VOXCAST_VALIDATION`
    /// (1: required, 0: off, unset: auto; anything else: auto, with a
    /// warning); the fence timeout from `VOXCAST_FENCE_TIMEOUT`, in seconds
    /// (unset or not a positive number: the default, the latter with a warning).
    pub fn from_env() -> Self {
        GpuOptions {
            device: None,
            validation: Validation::from_var(std::env::var("VOXCAST_VALIDATION")),
            fence_timeout: fence_timeout_from_var(std::env::var("VOXCAST_FENCE_TIMEOUT")),
        }
    }
}

/// A timeout in seconds, as `--fence-timeout` and `VOXCAST_FENCE_TIMEOUT`
/// take it: positive and finite (at most a year).
pub fn parse_timeout(text: &str) -> Result<Duration, String> {
    let seconds: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if !(seconds > 0.0 && seconds <= 3.2e7) {
        return Err(format!("{text:?} seconds is not in (0, 3.2e7]"));
    }
    Ok(Duration::from_secs_f64(seconds))
}

/// Parses the value of `VOXCAST_FENCE_TIMEOUT` (see `GpuOptions::from_env`).
fn fence_timeout_from_var(value: std::result::Result<String, std::env::VarError>) -> Duration {
    match value {
        Err(std::env::VarError::NotPresent) => DEFAULT_FENCE_TIMEOUT,
        Ok(text) => parse_timeout(&text).unwrap_or_else(|e| {
            eprintln!(
                "voxcast: warning: VOXCAST_FENCE_TIMEOUT: {e}; using {DEFAULT_FENCE_TIMEOUT:?}"
            );
            DEFAULT_FENCE_TIMEOUT
        }),
        Err(_) => {
            eprintln!(
                "voxcast: warning: VOXCAST_FENCE_TIMEOUT is not valid UTF-8; using the default"
            );
            DEFAULT_FENCE_TIMEOUT
        }
    }
}

impl Validation {
    /// Parses the value of `VOXCAST_VALIDATION` (see `GpuOptions::from_env`).
    pub(super) fn from_var(value: std::result::Result<String, std::env::VarError>) -> Self {
        match value.as_deref() {
            Ok("1") => Validation::Required,
            Ok("0") => Validation::Off,
            Err(std::env::VarError::NotPresent) => Validation::Auto,
            Ok(other) => {
                eprintln!(
                    "voxcast: warning: VOXCAST_VALIDATION={other:?} is not 0 or 1; using auto"
                );
                Validation::Auto
            }
            Err(_) => {
                eprintln!("voxcast: warning: VOXCAST_VALIDATION is not valid UTF-8; using auto");
                Validation::Auto
            }
        }
    }
}

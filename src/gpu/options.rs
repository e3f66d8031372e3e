//! How to set up the GPU: the device to pick and the validation layer's use.
//! A leaf module: `context` reads these, `Gpu::new` takes them.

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

/// How to set up the GPU.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GpuOptions {
    /// The device to use; `None` prefers discrete, integrated, virtual, CPU, other.
    pub device: Option<DeviceSelector>,
    /// Validation layer use.
    pub validation: Validation,
}

impl GpuOptions {
    /// Automatic device choice; validation from `VOXCAST_VALIDATION`
    /// (1: required, 0: off, unset: auto; anything else: auto, with a warning).
    pub fn from_env() -> Self {
        GpuOptions {
            device: None,
            validation: Validation::from_var(std::env::var("VOXCAST_VALIDATION")),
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

//! The library's error type. The binary and the tests wrap it in `anyhow`.

use ash::vk;

/// Everything that can go wrong in voxcast, with enough context to act on.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The Vulkan loader (`libvulkan.so.1`) could not be opened.
    #[error("cannot load the Vulkan loader ({0}); install libvulkan1 and a driver (scripts/setup.sh does)")]
    NoLoader(String),
    /// No Vulkan device matched, or none exists.
    #[error("no usable Vulkan device: {0}")]
    NoDevice(String),
    /// The device lacks a feature, format or limit this scene needs.
    #[error("unsupported on this device: {0}")]
    Unsupported(String),
    /// Device or host memory ran out (or would, by the checks made before allocating).
    #[error("out of memory: {0}")]
    OutOfMemory(String),
    /// The device was lost (driver crash, timeout).
    #[error("Vulkan device lost during {0}")]
    DeviceLost(String),
    /// A submission did not finish within `GpuOptions::fence_timeout`: the
    /// device hangs, or the limit is too short for the work.
    #[error("{0}")]
    Timeout(String),
    /// Any other Vulkan call that failed.
    #[error("Vulkan call failed: {context}: {result}")]
    Vulkan {
        /// What the call returned.
        result: vk::Result,
        /// Which call, doing what.
        context: String,
    },
    /// A shader failed to compile: a bug in voxcast, with glslang's log.
    #[error("shader compilation failed (a bug in voxcast): {0}")]
    Shader(String),
    /// Bad input: a malformed file, an absurd size, a bad parameter.
    #[error("{0}")]
    Input(String),
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error (shown in the message, not chained as a
        /// source, so `{:#}` does not print it twice).
        cause: std::io::Error,
    },
}

/// Shorthand used across the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An `Input` error from anything printable.
    pub fn input(message: impl Into<String>) -> Self {
        Error::Input(message.into())
    }
}

/// Adds context to a raw `vk::Result`, mapping the results that have their own variant.
pub(crate) trait VkContext<T> {
    /// Names the call that failed.
    fn vk_context(self, context: &str) -> Result<T>;
}

impl<T> VkContext<T> for std::result::Result<T, vk::Result> {
    fn vk_context(self, context: &str) -> Result<T> {
        self.map_err(|result| match result {
            vk::Result::ERROR_OUT_OF_DEVICE_MEMORY | vk::Result::ERROR_OUT_OF_HOST_MEMORY => {
                Error::OutOfMemory(format!("{context}: {result}"))
            }
            vk::Result::ERROR_DEVICE_LOST => Error::DeviceLost(context.to_string()),
            _ => Error::Vulkan {
                result,
                context: context.to_string(),
            },
        })
    }
}

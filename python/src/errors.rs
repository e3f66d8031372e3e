//! voxcast's errors as the Python exceptions users expect: bad arguments
//! and bad data raise ValueError, files FileNotFoundError or OSError, the
//! device RuntimeError, each with the command line's message.

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::PyErr;
use voxcast::Error;

/// The exception for a voxcast error.
pub fn to_python(error: Error) -> PyErr {
    let message = error.to_string();
    match error {
        Error::Input(_) => PyValueError::new_err(message),
        Error::Io { cause, .. } if cause.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(message)
        }
        Error::Io { .. } => PyOSError::new_err(message),
        Error::NoLoader(_)
        | Error::NoDevice(_)
        | Error::Unsupported(_)
        | Error::OutOfMemory(_)
        | Error::DeviceLost(_)
        | Error::Timeout(_)
        | Error::Vulkan { .. }
        | Error::Shader(_) => PyRuntimeError::new_err(message),
    }
}

/// `?` on voxcast results in functions returning `PyResult`.
pub trait OrRaise<T> {
    /// The value, or the error as its Python exception.
    fn or_raise(self) -> pyo3::PyResult<T>;
}

impl<T> OrRaise<T> for voxcast::Result<T> {
    fn or_raise(self) -> pyo3::PyResult<T> {
        self.map_err(to_python)
    }
}

/// A ValueError with `message` (arguments the library never sees).
pub fn bad_argument(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

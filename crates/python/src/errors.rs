//! Rust errors as Python exceptions: `ScenarioError` for a bad file or record (with the
//! file, record index and byte offset as attributes), `FileNotFoundError` /
//! `PermissionError` / `OSError` for the operating system's, `ValueError` for bad values.

use nashformer_scene::{Error as SceneError, RecordLocation};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyPermissionError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    nashformer,
    ScenarioError,
    PyValueError,
    "A scenario file or one of its records is unreadable or breaks the format. Its message names the file, the record and the byte offset; so do its attributes `path`, `record_index` and `byte_offset` (`None` where the error is not in one record)."
);

/// A `ValueError` with this message.
pub fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// Where in a file a scene-crate error happened, when it happened in one record.
fn location(error: &SceneError) -> Option<&RecordLocation> {
    match error {
        SceneError::Truncated { at, .. }
        | SceneError::CrcMismatch { at, .. }
        | SceneError::RecordTooLong { at, .. }
        | SceneError::Decode { at, .. }
        | SceneError::TfExample { at, .. }
        | SceneError::Invalid { at, .. } => Some(at),
        _ => None,
    }
}

/// A `ScenarioError` with this message and the attributes of `at`.
fn scenario_exception(py: Python<'_>, message: String, at: Option<&RecordLocation>) -> PyErr {
    let err = ScenarioError::new_err(message);
    let value = err.value(py);
    // Setting an attribute on a fresh exception instance does not fail in practice; if it
    // did, the message still names everything.
    let _ = value.setattr("path", at.map(|a| a.path.display().to_string()));
    let _ = value.setattr("record_index", at.map(|a| a.record_index));
    let _ = value.setattr("byte_offset", at.map(|a| a.byte_offset));
    err
}

/// The matching Python exception of an OS error: `errno`, `strerror` (this message) and
/// `filename` set where they are known.
fn os_exception(error: &std::io::Error, message: String, path: Option<&std::path::Path>) -> PyErr {
    macro_rules! raise {
        ($kind:ty) => {
            match (error.raw_os_error(), path) {
                (Some(errno), Some(path)) => <$kind>::new_err((errno, message, path.display().to_string())),
                (Some(errno), None) => <$kind>::new_err((errno, message)),
                _ => <$kind>::new_err(message),
            }
        };
    }
    match error.kind() {
        std::io::ErrorKind::NotFound => raise!(PyFileNotFoundError),
        std::io::ErrorKind::PermissionDenied => raise!(PyPermissionError),
        _ => raise!(PyOSError),
    }
}

/// A scene-crate error as a Python exception (see the module doc).
pub fn scene_error(py: Python<'_>, error: &SceneError) -> PyErr {
    match error {
        SceneError::Io { source, path } => os_exception(source, source.to_string(), Some(path)),
        _ => scenario_exception(py, error.to_string(), location(error)),
    }
}

/// An `anyhow` error (from the application layer) as a Python exception with the whole
/// chain as its message: a scene-crate or OS error anywhere in the chain decides its
/// type; anything else is a `ValueError`.
pub fn app_error(py: Python<'_>, error: &anyhow::Error) -> PyErr {
    let message = format!("{error:#}");
    for cause in error.chain() {
        if let Some(scene) = cause.downcast_ref::<SceneError>() {
            return match scene {
                SceneError::Io { source, path } => os_exception(source, message, Some(path)),
                _ => scenario_exception(py, message, location(scene)),
            };
        }
        if let Some(io) = cause.downcast_ref::<std::io::Error>() {
            return os_exception(io, message, None);
        }
    }
    value_error(message)
}

//! A file a backend reads (a replay, a calibration) that cannot be used: the error names the
//! file and what is wrong in it.

use std::path::Path;

/// A file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be read.
    #[error("{path}: {reason}")]
    Io {
        /// File or directory.
        path: String,
        /// Why.
        reason: String,
    },
    /// The file's content is wrong.
    #[error("{path}: {reason}")]
    Format {
        /// File.
        path: String,
        /// What is wrong, naming the field.
        reason: String,
    },
}

/// The error that `path`'s content is wrong, and how.
pub fn format_error(path: &Path, reason: impl Into<String>) -> FileError {
    FileError::Format {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

/// The text of `path`, or the error naming it.
pub fn read(path: &Path) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|e| FileError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

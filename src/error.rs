//! The one error type of `idr`. Every failure a user can cause names the file (or argument)
//! and what is wrong with it; library code returns these instead of panicking on user data.

use std::path::{Path, PathBuf};

/// An error with the place it happened.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An image file exists but does not decode (truncated, not a PNG, ...).
    #[error("{}: cannot decode image: {source}", path.display())]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    /// A file or folder was read but its content is wrong: a missing key, a count or size
    /// mismatch, a singular camera, a malformed mesh line.
    #[error("{}: {msg}", path.display())]
    Data { path: PathBuf, msg: String },
    /// A command-line argument or option has an impossible value.
    #[error("invalid argument: {0}")]
    Invalid(String),
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Bad content in `path`.
    pub fn data(path: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Error::Data {
            path: path.as_ref().to_path_buf(),
            msg: msg.into(),
        }
    }

    /// An I/O failure on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }
}

//! The crate's one error type: bad input is reported, never panicked on.

use thiserror::Error;

/// Why a perception stage could not produce a result.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PerceptionError {
    /// A cloud that a stage needs was empty (e.g. an ICP scan with no valid depth).
    #[error("empty point cloud: {0}")]
    EmptyCloud(&'static str),
    /// Too few points survived for the stage to be meaningful.
    #[error("too few points for {stage}: {got} < {need}")]
    TooFewPoints {
        stage: &'static str,
        got: usize,
        need: usize,
    },
    /// A frame whose buffers do not match its intrinsics.
    #[error("malformed frame: {0}")]
    MalformedFrame(String),
    /// An image whose buffer does not match its size.
    #[error("malformed image: {0}")]
    MalformedImage(String),
    /// A configuration value out of its valid range.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// The k-d tree could not be built (e.g. non-finite coordinates).
    #[error("k-d tree construction failed: {0}")]
    KdTree(String),
    /// The SIFT backend refused the input.
    #[error("feature extraction failed: {0}")]
    Features(String),
    /// Writing a debug file failed.
    #[error("i/o error: {0}")]
    Io(String),
}

impl From<std::io::Error> for PerceptionError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e.to_string())
    }
}

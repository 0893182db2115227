//! The one error type of the crate: every message names the metadata key or the tensor at fault
//! and says what was expected, so that a submitter can fix the file (and the Python binding can
//! raise it as a one-line `ValueError`).

use thiserror::Error;

/// Why a policy file was refused, or why a call on a loaded policy failed.
#[derive(Debug, Error)]
pub enum PolicyError {
    /// The file could not be read.
    #[error("cannot read policy file {path:?}: {source}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The bytes are not a safetensors file (truncated, bad header, overlapping tensors, ...).
    #[error("not a valid safetensors file: {0}")]
    Container(String),
    /// A required metadata key is absent.
    #[error("metadata key `{key}` is missing: expected {expected}")]
    MissingKey {
        /// The key.
        key: String,
        /// What it should hold.
        expected: String,
    },
    /// A metadata key the format does not define.
    #[error("unknown metadata key `{key}`: allowed {allowed}")]
    UnknownKey {
        /// The key.
        key: String,
        /// The keys the format defines.
        allowed: String,
    },
    /// A metadata value of the wrong type or out of range.
    #[error("metadata `{key}` = {got}: expected {expected}")]
    BadValue {
        /// The key, with a JSON path inside it where useful (`layers[2].op`).
        key: String,
        /// The value found (shortened).
        got: String,
        /// What is allowed.
        expected: String,
    },
    /// A tensor the metadata refers to (or the format requires) is absent.
    #[error("tensor `{name}` is missing: expected {expected}")]
    MissingTensor {
        /// The tensor name.
        name: String,
        /// Its expected dtype and shape, and who refers to it.
        expected: String,
    },
    /// A tensor of the wrong dtype or shape, or with values out of range.
    #[error("tensor `{name}`: {got}, expected {expected}")]
    BadTensor {
        /// The tensor name.
        name: String,
        /// What it is.
        got: String,
        /// What it should be.
        expected: String,
    },
    /// A tensor no part of the metadata uses (a file holds exactly the tensors it needs).
    #[error("tensor `{name}` is not used by the metadata (`layers`, `obs_normalization`): remove it")]
    UnusedTensor {
        /// The tensor name.
        name: String,
    },
    /// A buffer of the wrong length passed to [`crate::Mlp::act`].
    #[error("`{name}` has length {got}, expected {expected}")]
    Shape {
        /// The argument.
        name: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
}

/// Shortens a value for a message (at most 80 characters).
pub(crate) fn short(text: impl std::fmt::Display) -> String {
    let text = text.to_string();
    if text.chars().count() <= 80 {
        text
    } else {
        format!("{}...", text.chars().take(77).collect::<String>())
    }
}

impl PolicyError {
    pub(crate) fn bad(
        key: impl Into<String>,
        got: impl std::fmt::Display,
        expected: impl Into<String>,
    ) -> Self {
        Self::BadValue { key: key.into(), got: short(got), expected: expected.into() }
    }
}

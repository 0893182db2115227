//! Conversion of the Rust error types into Python exceptions.
//!
//! Every error that crosses the boundary is a Python exception with a message that names the
//! offending argument or configuration field and what is allowed:
//!
//! * [`ConfigError`] (an invalid configuration value) → `ValueError`, with its `Display`, e.g.
//!   ``invalid `dt_s` = -1: allowed finite, in (0, 0.1] s``;
//! * [`BatchError::Shape`] and [`BatchError::Threads`] (a `threads` argument above
//!   [`MAX_THREADS`](env_core::batch::MAX_THREADS)) → `ValueError`;
//! * [`BatchError::ThreadPool`] (the system could not start the threads) → `RuntimeError`;
//! * stepping a finished episode ([`EpisodeOver`], [`BatchError::EpisodeOver`]) →
//!   [`EpisodeOverError`], a `RuntimeError` subclass (a call-order error, not a bad value).

use env_core::batch::BatchError;
use env_core::env::EpisodeOver;
use env_core::ConfigError;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::PyErr;

pyo3::create_exception!(
    spherical_gym._native,
    EpisodeOverError,
    PyRuntimeError,
    "An environment was stepped after its episode ended (terminated or truncated): call reset() first."
);

/// A configuration error as a `ValueError` naming the field and its allowed range.
pub fn config_error(e: ConfigError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A batched-stepping error as a Python exception.
pub fn batch_error(e: BatchError) -> PyErr {
    match e {
        BatchError::Shape { .. } | BatchError::Threads { .. } => PyValueError::new_err(e.to_string()),
        BatchError::EpisodeOver { .. } => EpisodeOverError::new_err(e.to_string()),
        BatchError::ThreadPool { .. } => PyRuntimeError::new_err(e.to_string()),
    }
}

/// Stepping a finished single environment.
pub fn episode_over(e: EpisodeOver) -> PyErr {
    EpisodeOverError::new_err(e.to_string())
}

/// A `ValueError` for argument `name` with value `value` and the allowed range `allowed`, in the
/// same format as [`ConfigError`].
pub fn invalid_argument(name: &str, value: impl std::fmt::Display, allowed: &str) -> PyErr {
    config_error(ConfigError::new(name, value, allowed))
}

/// Checks the base `seed` of `n` environments seeded `seed + i` (argument `count` names `n`): a
/// `ValueError` where the last seed would pass 2**64 − 1 and wrap to a smaller one (repeating
/// another seed's episodes), allowed `[0, 2**64 - n]`.
pub fn check_batch_seed(seed: u64, n: usize, count: &str) -> pyo3::PyResult<()> {
    let last = (n as u64).saturating_sub(1);
    if seed > u64::MAX - last {
        return Err(PyValueError::new_err(format!(
            "invalid `seed` = {seed}: allowed an integer in [0, 2**64 - {count}] (environment i \
             gets seed + i; {count} = {n})"
        )));
    }
    Ok(())
}

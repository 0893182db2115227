//! Learned policies of spherical-gym without pickles: a stable-baselines3 actor exported as a
//! safetensors file (weights, VecNormalize statistics, and metadata saying how to act with them),
//! validated on load and evaluated in Rust.
//!
//! * [`format`]: the file format, its keys and tensors, and [`PolicyFile`], the validated file;
//! * [`mlp`]: [`Mlp`], the network (normalize → layers → output map) acting on batches;
//! * [`kernel`]: the two dense-layer kernels (dot products for small batches, sgemm for large);
//! * [`error`]: [`PolicyError`], naming the key or tensor at fault.
//!
//! Loading a policy file runs no code from it: safetensors is a JSON header and raw little-endian
//! arrays. The closed loop that evaluates a [`PolicyFile`] is in `baselines::closed_loop`.

pub mod error;
pub mod format;
pub mod kernel;
pub mod mlp;

pub use error::PolicyError;
pub use format::{ActionMode, EnvOptions, PolicyFile, FORMAT, FORMAT_VERSION};
pub use kernel::{Kernel, GEMM_MIN_ROWS};
pub use mlp::{Activation, Layer, Linear, Mlp, Normalizer, OutputMap, Scratch};

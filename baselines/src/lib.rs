//! Reference controllers of spherical-gym and a Mamdani fuzzy inference engine.
//!
//! * [`controller`]: the [`Controller`] trait, the serde-tagged
//!   [`ControllerSpec`] with its presets and factory, and the
//!   torque → normalized action map;
//! * [`smc`], [`aflsmc`] (with [`approximator`] and [`supervisor`]), [`pid`], [`ctc`]: the laws
//!   (equations in `docs/controllers.md`);
//! * [`model`]: the nominal model they use;
//! * [`batch`]: one controller per environment of a batch;
//! * [`closed_loop`]: closed-loop episodes and parallel evaluation, entirely in Rust;
//! * [`fuzzy`]: the Mamdani engine.

pub mod aflsmc;
pub mod approximator;
pub mod batch;
pub mod closed_loop;
pub mod controller;
pub mod ctc;
pub mod filter;
pub mod fuzzy;
pub mod gains;
pub mod model;
pub mod pid;
pub mod smc;
pub mod supervisor;

pub use batch::ControllerBatch;
pub use closed_loop::{evaluate, run_episode, run_episode_trace, EpisodeResult, Trace};
pub use controller::{torque_to_action, Controller, ControllerSpec};

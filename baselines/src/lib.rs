//! Reference controllers of spherical-gym and a Mamdani fuzzy inference engine.
//!
//! Layered, each module importing only the ones above it:
//!
//! * [`controller`]: the [`Controller`] trait alone, with [`decode`] (the observation decoder of
//!   the closed loops, which leaves out the angles a law does not read);
//! * [`smc`], [`aflsmc`] (with [`approximator`] and [`supervisor`]), [`pid`], [`ctc`]: the laws
//!   (equations in `docs/controllers.md`), with [`model`] (the nominal model they use),
//!   [`gains`] (their validation helpers), [`filter`] (the optional rate filter in front of
//!   any of them) and [`estimator`] (the state estimation stage in front of any of them: a Kalman
//!   filter on the nominal model, Levant's differentiator);
//! * [`any_controller`]: [`AnyController`], the `Clone` enum of every law;
//! * [`tuned`]: the per-scenario presets tuned on the validation splits (data only);
//! * [`spec`]: [`ControllerSpec`], the serde-tagged description with its presets, JSON overrides
//!   and factory; [`action`]: the torque → normalized action map;
//! * [`batch`]: one controller per environment of a batch;
//! * [`residual`]: the residual action mode as environment wrappers ([`ResidualEnv`],
//!   [`ResidualBatch`]);
//! * [`learned`]: [`LearnedPolicy`], a safetensors policy file (the `policy` crate) made ready for
//!   the closed loop;
//! * [`closed_loop`]: closed-loop episodes and parallel evaluation of the controllers, of
//!   residual policies and of learned policies, entirely in Rust;
//! * [`fuzzy`]: the Mamdani engine.

pub mod action;
pub mod aflsmc;
pub mod any_controller;
pub mod approximator;
pub mod batch;
pub mod closed_loop;
pub mod controller;
pub mod ctc;
pub mod decode;
pub mod estimator;
pub mod filter;
pub mod fuzzy;
pub mod gains;
pub mod learned;
pub mod model;
pub mod pid;
pub mod residual;
pub mod smc;
pub mod spec;
pub mod supervisor;
pub mod tuned;

pub use action::torque_to_action;
pub use any_controller::AnyController;
pub use batch::ControllerBatch;
pub use closed_loop::{
    evaluate, evaluate_policy, evaluate_residual, run_episode, run_episode_trace, run_policy_trace,
    run_residual_episode, EpisodeResult, Trace,
};
pub use controller::Controller;
pub use learned::LearnedPolicy;
pub use residual::{ResidualBatch, ResidualEnv};
pub use spec::ControllerSpec;

//! The controller interface, and nothing else: every law ([`crate::smc`], [`crate::aflsmc`],
//! [`crate::pid`], [`crate::ctc`], the [`crate::filter`] wrapper) implements it and imports only
//! this module, [`crate::decode`] and its own helpers. The enum of all of them is [`crate::any_controller`], their
//! serde description and factory [`crate::spec`].

use env_core::observation::DecodedObservation;
use env_core::Vec3;

use crate::decode::ObservationNeeds;

/// A feedback law acting on the decoded observation (no privileged state) with the nominal model.
pub trait Controller: Send + Sync + std::fmt::Debug {
    /// Clears internal state (integrators, adaptive parameters, filters) for a new episode.
    fn reset(&mut self);
    /// Generalized torque command τ (N·m) from a decoded observation.
    fn act(&mut self, obs: &DecodedObservation) -> Vec3;
    /// The angle vectors of the observation that [`act`](Self::act) reads: the closed loops
    /// decode only these ([`crate::decode::decode_needed`]; the others are NaN), which saves an
    /// `atan2` per vector left out. Every field by default.
    fn needs(&self) -> ObservationNeeds {
        ObservationNeeds::ALL
    }
}

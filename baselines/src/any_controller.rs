//! [`AnyController`]: every reference controller in one `Clone` enum, what
//! [`ControllerSpec::build`](crate::spec::ControllerSpec::build) returns.
//!
//! An enum rather than a `Box<dyn Controller>` so that a controller, with its whole internal state
//! (integrators, adaptive parameters, filters), can be deep-copied: a residual-mode environment
//! ([`crate::residual`]) is then copied exactly like a torque-mode one. `act` dispatches with one
//! `match` (no virtual call, no allocation).

use env_core::observation::DecodedObservation;
use env_core::Vec3;

use crate::aflsmc::Aflsmc;
use crate::controller::Controller;
use crate::ctc::Ctc;
use crate::decode::ObservationNeeds;
use crate::estimator::{Estimated, Estimator};
use crate::filter::RateFiltered;
use crate::pid::Pid;
use crate::smc::Smc;

/// One of the reference controllers, optionally behind the rate filter.
#[derive(Clone, Debug)]
pub enum AnyController {
    /// Sliding mode control.
    Smc(Smc),
    /// Adaptive fuzzy sliding mode control (boxed: it is several times larger than the others).
    Aflsmc(Box<Aflsmc>),
    /// PID.
    Pid(Pid),
    /// Computed-torque control.
    Ctc(Ctc),
    /// A controller whose rate inputs are low-pass filtered (`rate_filter_hz` > 0).
    RateFiltered(Box<RateFiltered<AnyController>>),
    /// A controller behind a state estimator (`estimator` other than `none`).
    Estimated(Box<Estimated<AnyController>>),
}

impl AnyController {
    /// The kind of the law: `smc`, `aflsmc`, `pid` or `ctc` (through the rate filter).
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Smc(_) => "smc",
            Self::Aflsmc(_) => "aflsmc",
            Self::Pid(_) => "pid",
            Self::Ctc(_) => "ctc",
            Self::RateFiltered(f) => f.inner().kind(),
            Self::Estimated(e) => e.inner().kind(),
        }
    }

    /// Whether [`act`](Controller::act) is [`commanded_acceleration`](Self::commanded_acceleration),
    /// the nominal inverse dynamics Ĥ(q)·a + v̂(q, q̇) at it, then [`finish_act`](Self::finish_act):
    /// plain SMC, AFLSMC and CTC (not behind a filter or an estimator). The closed loop then evaluates
    /// the inverse dynamics of a whole lane group at once
    /// ([`inverse_dynamics_group`](crate::model::inverse_dynamics_group)).
    pub fn splits_at_inverse_dynamics(&self) -> bool {
        matches!(self, Self::Smc(_) | Self::Aflsmc(_) | Self::Ctc(_))
    }

    /// The first half of `act` (see [`splits_at_inverse_dynamics`](Self::splits_at_inverse_dynamics)):
    /// the acceleration whose nominal inverse dynamics the law starts from, rad/s². Panics for a
    /// controller that does not split.
    #[inline]
    pub fn commanded_acceleration(&mut self, obs: &DecodedObservation) -> Vec3 {
        match self {
            Self::Smc(c) => c.commanded_acceleration(obs),
            Self::Aflsmc(c) => c.commanded_acceleration(obs),
            Self::Ctc(c) => c.commanded_acceleration(obs),
            _ => panic!("commanded_acceleration: {} does not split at the inverse dynamics", self.kind()),
        }
    }

    /// The second half of `act`: τ from `tau` = Ĥ(q)·a + v̂(q, q̇), N·m, at the acceleration the
    /// preceding [`commanded_acceleration`](Self::commanded_acceleration) of the same `obs`
    /// returned. Panics for a controller that does not split.
    #[inline]
    pub fn finish_act(&mut self, obs: &DecodedObservation, tau: Vec3) -> Vec3 {
        match self {
            Self::Smc(c) => c.finish_act(tau),
            Self::Aflsmc(c) => c.finish_act(obs, tau),
            Self::Ctc(c) => c.finish_act(obs, tau),
            _ => panic!("finish_act: {} does not split at the inverse dynamics", self.kind()),
        }
    }

    /// `self` behind `estimator` when there is one, else `self` unchanged.
    pub fn with_estimator(self, estimator: Option<Estimator>) -> Self {
        match estimator {
            Some(e) => Self::Estimated(Box::new(Estimated::new(self, e))),
            None => self,
        }
    }

    /// `self` behind a rate filter of cut-off `cutoff_hz` at control period `dt_s` when
    /// `cutoff_hz` > 0, else `self` unchanged.
    pub fn with_rate_filter(self, cutoff_hz: f64, dt_s: f64) -> Self {
        if cutoff_hz > 0.0 {
            Self::RateFiltered(Box::new(RateFiltered::new(self, cutoff_hz, dt_s)))
        } else {
            self
        }
    }
}

impl Controller for AnyController {
    #[inline]
    fn reset(&mut self) {
        match self {
            Self::Smc(c) => c.reset(),
            Self::Aflsmc(c) => c.reset(),
            Self::Pid(c) => c.reset(),
            Self::Ctc(c) => c.reset(),
            Self::RateFiltered(c) => c.reset(),
            Self::Estimated(c) => c.reset(),
        }
    }

    #[inline]
    fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
        match self {
            Self::Smc(c) => c.act(obs),
            Self::Aflsmc(c) => c.act(obs),
            Self::Pid(c) => c.act(obs),
            Self::Ctc(c) => c.act(obs),
            Self::RateFiltered(c) => c.act(obs),
            Self::Estimated(c) => c.act(obs),
        }
    }

    #[inline]
    fn needs(&self) -> ObservationNeeds {
        match self {
            Self::Smc(c) => c.needs(),
            Self::Aflsmc(c) => c.needs(),
            Self::Pid(c) => c.needs(),
            Self::Ctc(c) => c.needs(),
            Self::RateFiltered(c) => c.needs(),
            Self::Estimated(c) => c.needs(),
        }
    }
}

impl From<Smc> for AnyController {
    fn from(c: Smc) -> Self {
        Self::Smc(c)
    }
}

impl From<Aflsmc> for AnyController {
    fn from(c: Aflsmc) -> Self {
        Self::Aflsmc(Box::new(c))
    }
}

impl From<Pid> for AnyController {
    fn from(c: Pid) -> Self {
        Self::Pid(c)
    }
}

impl From<Ctc> for AnyController {
    fn from(c: Ctc) -> Self {
        Self::Ctc(c)
    }
}

#[cfg(test)]
mod tests {
    use env_core::params::PlantParams;

    use super::*;
    use crate::aflsmc::AflsmcGains;
    use crate::smc::SmcGains;

    fn obs(k: u32) -> DecodedObservation {
        let x = f64::from(k);
        DecodedObservation {
            e: Vec3::new(0.01, -0.02, 0.03) * x.sin(),
            ed: Vec3::new(0.5, 0.1, -0.4) * x.cos(),
            ..Default::default()
        }
    }

    /// A clone carries the whole internal state: it continues exactly where the original is.
    #[test]
    fn a_clone_continues_bit_for_bit() {
        let gains = AflsmcGains::default();
        let afl = Aflsmc::new(&gains, &PlantParams::NOMINAL, 1e-3).unwrap();
        let smc = Smc::new(&SmcGains { integral: true, ..SmcGains::default() }, &PlantParams::NOMINAL, 1e-3)
            .unwrap();
        for mut c in [AnyController::from(afl), AnyController::from(smc).with_rate_filter(50.0, 1e-3)] {
            for k in 0..200 {
                c.act(&obs(k));
            }
            let mut copy = c.clone();
            for k in 200..400 {
                assert_eq!(c.act(&obs(k)), copy.act(&obs(k)), "{} step {k}", c.kind());
            }
            // The copy is independent: resetting it leaves the original's state alone.
            copy.reset();
            assert_ne!(copy.act(&obs(400)), c.act(&obs(400)), "{}", c.kind());
        }
    }

    #[test]
    fn the_filter_is_added_only_for_a_positive_cut_off() {
        let smc =
            || AnyController::from(Smc::new(&SmcGains::default(), &PlantParams::NOMINAL, 1e-3).unwrap());
        assert!(matches!(smc().with_rate_filter(0.0, 1e-3), AnyController::Smc(_)));
        let filtered = smc().with_rate_filter(10.0, 1e-3);
        assert!(matches!(filtered, AnyController::RateFiltered(_)));
        assert_eq!(filtered.kind(), "smc");
    }
}

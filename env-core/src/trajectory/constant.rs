//! Constant generator: regulation to a fixed, possibly randomized, set point.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::limits::{angle_bound, field_i};
use super::{uniform, Trajectory, TrajectoryLimits};
use crate::error::{check_range, ConfigError};
use crate::Vec3;

/// Fixed set point (JSON `kind`: `constant`):
///
/// q_d = q_rad + u,  u_i ~ U[−spread_i, spread_i],  q̇_d = q̈_d = 0,
///
/// the spread drawn once per episode ([`ConstantSpec::instantiate`]).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ConstantSpec {
    /// Nominal set point (rad).
    pub q_rad: [f64; 3],
    /// Half-width of the random spread per axis (rad). Default 0 (deterministic).
    #[serde(default)]
    pub spread_rad: [f64; 3],
}

impl ConstantSpec {
    /// Checks the spec against `limits` (assumed valid): every |q_i| and spread_i ≥ 0 within the
    /// angle bound of its axis, and |q_i| + spread_i ≤ angle (α, β).
    pub fn validate(&self, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
        let Self { q_rad, spread_rad } = self;
        for i in 0..3 {
            let bound = angle_bound(i, limits);
            check_range(&field_i("q_rad", i), q_rad[i], -bound, bound, "rad")?;
            check_range(&field_i("spread_rad", i), spread_rad[i], 0.0, bound, "rad")?;
            if i < 2 {
                limits.check_angle(|| field_i("spread_rad", i), i, q_rad[i].abs() + spread_rad[i])?;
            }
        }
        Ok(())
    }

    /// Draws the set point and returns the concrete trajectory. Draws: u_i ~ U[−spread_i,
    /// spread_i] for α, β, γ in order, only for axes with spread_i > 0. The spec must have passed
    /// [`validate`](Self::validate).
    pub fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R) -> Trajectory {
        let mut q = Vec3::from(self.q_rad);
        for i in 0..3 {
            if self.spread_rad[i] > 0.0 {
                q[i] += uniform(rng, -self.spread_rad[i], self.spread_rad[i]);
            }
        }
        Trajectory::Constant { q }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::expect_field;
    use super::super::{Reference, TrajectorySpec};
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn constant(q: [f64; 3], spread: [f64; 3]) -> TrajectorySpec {
        TrajectorySpec::Constant(ConstantSpec { q_rad: q, spread_rad: spread })
    }

    #[test]
    fn invalid_constants_are_rejected_with_the_field_named() {
        let l = TrajectoryLimits::default();
        expect_field(&constant([0.0, 1.1, 0.0], [0.0; 3]), &l, "trajectory.q_rad[1]");
        expect_field(&constant([0.8, 0.0, 0.0], [0.3, 0.0, 0.0]), &l, "trajectory.spread_rad[0]");
        expect_field(&constant([0.0; 3], [0.0, 0.0, -0.1]), &l, "trajectory.spread_rad[2]");
    }

    #[test]
    fn omitted_spread_gives_a_deterministic_set_point() {
        let c: TrajectorySpec =
            serde_json::from_str(r#"{"kind": "constant", "q_rad": [0.1, 0.2, 0.3]}"#).unwrap();
        assert_eq!(c, constant([0.1, 0.2, 0.3], [0.0; 3]));
        let traj = c.instantiate(&mut ChaCha8Rng::seed_from_u64(0), &TrajectoryLimits::default());
        assert_eq!(traj.sample(3.0), Reference::at_rest(Vec3::new(0.1, 0.2, 0.3)));
    }

    #[test]
    fn spread_draws_only_for_axes_with_a_spread() {
        let spec = ConstantSpec { q_rad: [0.1, 0.0, 0.0], spread_rad: [0.0, 0.2, 0.0] };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let Trajectory::Constant { q } = spec.instantiate(&mut rng) else { unreachable!() };
        // One draw, for β, from the same stream.
        let mut reference = ChaCha8Rng::seed_from_u64(5);
        let beta = uniform(&mut reference, -0.2, 0.2);
        assert_eq!(q, Vec3::new(0.1, beta, 0.0));
        assert_eq!(rng.random::<u64>(), reference.random::<u64>());
    }
}

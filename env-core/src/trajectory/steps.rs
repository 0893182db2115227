//! Smooth-steps generator: random set points joined by minimum-jerk transitions, the set points
//! derived from one seed by a counter-based hash so that nothing is stored per period.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use super::limits::{angle_bound, field, field_i};
use super::profile::{min_jerk, MIN_JERK_PEAK_ACCEL, MIN_JERK_PEAK_RATE};
use super::{default_true, Reference, Trajectory, TrajectoryLimits};
use crate::error::{check_positive, check_range, ConfigError};
use crate::Vec3;

/// Random set points joined by minimum-jerk transitions (JSON `kind`: `smooth_steps`). Time is
/// cut into periods of length P = `period_s`; during period k the reference holds set point p_k
/// for P − T, then moves to p_{k+1} in T = `transition_s`:
///
/// q_d(t) = p_k + (p_{k+1} − p_k) · σ(clamp((t − kP − (P − T)) / T, 0, 1)),
/// σ(s) = 10s³ − 15s⁴ + 6s⁵,  k = ⌊t / P⌋  (t < 0 holds p_0).
///
/// Set points p_k,i = o_i + A_i·(2u − 1), u ∈ [0, 1), come from a hash of one random seed and k
/// ([`SmoothStepsTrajectory::set_point`]); p_0 = o when `start_at_offset`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SmoothStepsSpec {
    /// Centre o of the set-point box (rad). Default 0.
    #[serde(default)]
    pub offset_rad: [f64; 3],
    /// Half-widths A ≥ 0 of the set-point box per axis (rad).
    pub amplitude_rad: [f64; 3],
    /// Period P (hold + transition), in (0, 1e4] s.
    pub period_s: f64,
    /// Transition time T, in (0, P] s.
    pub transition_s: f64,
    /// Start (p_0) at the offset instead of a random set point. Default true.
    #[serde(default = "default_true")]
    pub start_at_offset: bool,
}

impl SmoothStepsSpec {
    /// Checks the spec against `limits` (assumed valid). A move spans at most Δ_i = 2A_i, so with
    /// the minimum-jerk peaks max σ' = 1.875 and max |σ''| = 10/√3 ≈ 5.7735:
    ///
    /// |o_i| + A_i ≤ angle (α, β),  1.875·2A_i / T ≤ rate,  5.7735·2A_i / T² ≤ accel.
    pub fn validate(&self, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
        let Self { offset_rad, amplitude_rad, period_s, transition_s, start_at_offset: _ } = self;
        check_positive(&field("period_s"), *period_s, 1.0e4, "s")?;
        check_positive(&field("transition_s"), *transition_s, *period_s, "s (at most period_s)")?;
        for i in 0..3 {
            let bound = angle_bound(i, limits);
            check_range(&field_i("offset_rad", i), offset_rad[i], -bound, bound, "rad")?;
            check_range(&field_i("amplitude_rad", i), amplitude_rad[i], 0.0, bound, "rad")?;
            let blame = || field_i("amplitude_rad", i);
            if i < 2 {
                limits.check_angle(blame, i, offset_rad[i].abs() + amplitude_rad[i])?;
            }
            let delta = 2.0 * amplitude_rad[i];
            let peak_rate = MIN_JERK_PEAK_RATE * delta / transition_s;
            let peak_accel = MIN_JERK_PEAK_ACCEL * delta / (transition_s * transition_s);
            limits.check_rate_accel(blame, i, peak_rate, peak_accel)?;
        }
        Ok(())
    }

    /// Returns the concrete trajectory. The only draw is the 64-bit set-point seed (one
    /// `rng.random::<u64>()`). The spec must have passed [`validate`](Self::validate).
    pub fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R) -> Trajectory {
        Trajectory::SmoothSteps(SmoothStepsTrajectory {
            offset: Vec3::from(self.offset_rad),
            amplitude: Vec3::from(self.amplitude_rad),
            period: self.period_s,
            transition: self.transition_s.min(self.period_s),
            seed: rng.random(),
            start_at_offset: self.start_at_offset,
        })
    }
}

/// splitmix64 finalizer (Steele, Lea, Flood 2014): a bijective 64-bit mixer.
#[inline]
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Concrete smooth steps (see [`SmoothStepsSpec`]): set points come from a hash of the seed and
/// the period index, nothing is stored per period, so sampling is O(1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothStepsTrajectory {
    offset: Vec3,
    amplitude: Vec3,
    period: f64,
    transition: f64,
    seed: u64,
    start_at_offset: bool,
}

impl SmoothStepsTrajectory {
    /// Set point p_k held during period k: p_0 = o when `start_at_offset`, else, with h_k =
    /// splitmix64(seed ⊕ splitmix64(k)) and u_k,i = (splitmix64(h_k + i) >> 11) · 2⁻⁵³ ∈ [0, 1),
    ///
    /// p_k,i = o_i + A_i·(2u_k,i − 1).
    pub fn set_point(&self, k: u64) -> Vec3 {
        if k == 0 && self.start_at_offset {
            return self.offset;
        }
        let h = splitmix64(self.seed ^ splitmix64(k));
        let mut p = self.offset;
        for i in 0..3 {
            let u = (splitmix64(h.wrapping_add(i as u64)) >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
            p[i] += self.amplitude[i] * (2.0 * u - 1.0);
        }
        p
    }

    /// The reference at `t` (s; t < 0 is treated as 0): with k = ⌊t/P⌋, τ = t − kP, hold
    /// H = P − T and s = (τ − H)/T, it holds p_k at rest while τ ≤ H, then
    ///
    /// q = p_k + Δ·σ(s),  q̇ = Δ·σ'(s)/T,  q̈ = Δ·σ''(s)/T²,  Δ = p_{k+1} − p_k.
    pub fn sample(&self, t: f64) -> Reference {
        let t = if t > 0.0 { t } else { 0.0 };
        let kf = (t / self.period).floor();
        let k = kf as u64;
        let tau = (t - kf * self.period).max(0.0).min(self.period);
        let hold = self.period - self.transition;
        let p0 = self.set_point(k);
        if tau <= hold {
            return Reference::at_rest(p0);
        }
        let p1 = self.set_point(k.wrapping_add(1));
        let delta = p1 - p0;
        let (s, ds, dds) = min_jerk((tau - hold) / self.transition);
        let inv = 1.0 / self.transition;
        Reference { q: p0 + delta * s, qd: delta * (ds * inv), qdd: delta * (dds * inv * inv) }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::expect_field;
    use super::super::TrajectorySpec;
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn smooth_steps_structure() {
        let spec = TrajectorySpec::preset("steps").unwrap();
        let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(1), &TrajectoryLimits::default());
        let Trajectory::SmoothSteps(s) = &traj else { panic!("not steps") };
        assert_eq!(traj.sample(0.0), Reference::at_rest(Vec3::zeros()));
        assert_eq!(traj.sample(-1.0), Reference::at_rest(Vec3::zeros()));
        for k in 0..20u64 {
            let t = k as f64 * 2.0;
            // Holds p_k at rest during the first 1.4 s of each period.
            assert_eq!(traj.sample(t + 0.7), Reference::at_rest(s.set_point(k)));
            assert!((traj.sample(t + 1.4).q - s.set_point(k)).norm() < 1e-12);
            // Ends the period at p_{k+1}.
            assert!((traj.sample(t + 2.0 - 1e-9).q - s.set_point(k + 1)).norm() < 1e-6);
            let p = s.set_point(k + 1);
            assert!(p[0].abs() <= 0.5 && p[1].abs() <= 0.5 && p[2].abs() <= 0.6);
        }
        assert_ne!(s.set_point(1), s.set_point(2));
    }

    #[test]
    fn far_future_samples_stay_finite_and_bounded() {
        let limits = TrajectoryLimits::default();
        let traj =
            TrajectorySpec::preset("steps").unwrap().instantiate(&mut ChaCha8Rng::seed_from_u64(3), &limits);
        for t in [1e5, 1e6 + 0.37, 1e7 + 1.9] {
            let r = traj.sample(t);
            assert!(r.q.iter().zip([0.5, 0.5, 0.6]).all(|(q, a)| q.abs() <= a + 1e-12), "{t}: {:?}", r.q);
        }
    }

    #[test]
    fn invalid_steps_are_rejected_with_the_field_named() {
        let l = TrajectoryLimits::default();
        let steps = |amp: [f64; 3], period: f64, transition: f64| {
            TrajectorySpec::SmoothSteps(SmoothStepsSpec {
                offset_rad: [0.0; 3],
                amplitude_rad: amp,
                period_s: period,
                transition_s: transition,
                start_at_offset: true,
            })
        };
        expect_field(&steps([0.5, 1.2, 0.5], 2.0, 0.6), &l, "trajectory.amplitude_rad[1]");
        expect_field(&steps([0.5, 0.5, 1.5], 2.0, 0.6), &l, "trajectory.amplitude_rad[2]"); // rate
        expect_field(&steps([0.5, 0.5, 0.5], 2.0, 3.0), &l, "trajectory.transition_s");
        expect_field(&steps([0.5, 0.5, 0.5], 0.0, 0.0), &l, "trajectory.period_s");
        expect_field(&steps([0.5, 0.5, 0.5], 2.0, 0.3), &l, "trajectory.amplitude_rad[0]");
        // accel
    }
}

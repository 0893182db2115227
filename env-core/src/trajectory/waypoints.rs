//! Waypoint generator: user points at strictly increasing times joined by a C² quintic spline.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::limits::{angle_bound, field, field_i, field_ik};
use super::profile::{quadratic_roots, quintic_eval};
use super::{Reference, Trajectory, TrajectoryLimits};
use crate::error::{check_range, ConfigError};
use crate::Vec3;

/// Most waypoints accepted.
pub const MAX_WAYPOINTS: usize = 100_000;
/// Largest time value accepted in a configuration (s).
pub const MAX_TIME_S: f64 = 1.0e6;

/// Samples per waypoint segment used (besides the exact extrema) to bound |α|, |β|.
const WAYPOINT_CHECK_SAMPLES: usize = 256;

/// User waypoints p_j at strictly increasing times t_j, joined by a C² spline (JSON `kind`:
/// `waypoints`): on each segment a quintic with knot velocities
///
/// v_j = (p_{j+1} − p_{j−1}) / (t_{j+1} − t_{j−1})
///
/// (Catmull-Rom style; v = 0 at the first and last point) and zero knot accelerations
/// ([`WaypointsTrajectory`] gives the coefficients). The reference holds p_0 before t_0 and the
/// last point after the final time. Nothing is random.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WaypointsSpec {
    /// Points [α, β, γ] (rad).
    pub points_rad: Vec<[f64; 3]>,
    /// Times (s), one per point.
    pub times_s: Vec<f64>,
}

impl WaypointsSpec {
    /// Checks the spec against `limits` (assumed valid): 2 to [`MAX_WAYPOINTS`] points, as many
    /// times as points, t_0 ∈ [0, 1e6] s, times finite and strictly increasing; then, on the exact
    /// spline, per segment and axis, the rate and acceleration extrema (at the segment ends and
    /// the roots of q̈ and q⃛ inside it) within the limits, and |α|, |β| sampled densely (257
    /// points per segment) within the angle limit. Segment j is blamed as `times_s[j + 1]`.
    pub fn validate(&self, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
        let (points, times) = (&self.points_rad, &self.times_s);
        if points.len() < 2 || points.len() > MAX_WAYPOINTS {
            return Err(ConfigError::new(
                field("points_rad"),
                format!("{} points", points.len()),
                format!("between 2 and {MAX_WAYPOINTS} points"),
            ));
        }
        if times.len() != points.len() {
            return Err(ConfigError::new(
                field("times_s"),
                format!("{} times", times.len()),
                format!("one time per point ({})", points.len()),
            ));
        }
        for (j, p) in points.iter().enumerate() {
            for (i, &v) in p.iter().enumerate() {
                let bound = angle_bound(i, limits);
                check_range(&field_ik("points_rad", j, i), v, -bound, bound, "rad")?;
            }
        }
        check_range(&field_i("times_s", 0), times[0], 0.0, MAX_TIME_S, "s")?;
        for j in 1..times.len() {
            let t = times[j];
            if !(t.is_finite() && t > times[j - 1] && t <= MAX_TIME_S) {
                return Err(ConfigError::new(
                    field_i("times_s", j),
                    t,
                    format!(
                        "finite, > times_s[{}] = {} and <= {MAX_TIME_S} s (strictly increasing)",
                        j - 1,
                        times[j - 1]
                    ),
                ));
            }
        }
        let traj = WaypointsTrajectory::new(points, times);
        for (j, seg) in traj.segments.iter().enumerate() {
            let seg_field = || field_i("times_s", j + 1);
            let dur = seg.t1 - seg.t0;
            for i in 0..3 {
                let c: [f64; 6] = std::array::from_fn(|n| seg.c[n][i]);
                // Rate extrema: ends and roots of q̈ = τ(6c3 + 12c4 τ + 20c5 τ²).
                // Acceleration extrema: ends and roots of q⃛ = 6c3 + 24c4 τ + 60c5 τ².
                let mut candidates = [0.0, dur, f64::NAN, f64::NAN, f64::NAN, f64::NAN];
                let r1 = quadratic_roots(20.0 * c[5], 12.0 * c[4], 6.0 * c[3]);
                let r2 = quadratic_roots(60.0 * c[5], 24.0 * c[4], 6.0 * c[3]);
                candidates[2..4].copy_from_slice(&r1);
                candidates[4..6].copy_from_slice(&r2);
                let (mut peak_rate, mut peak_accel) = (0.0_f64, 0.0_f64);
                for &tau in candidates.iter().filter(|tau| tau.is_finite() && **tau >= 0.0 && **tau <= dur) {
                    let (_, qd, qdd) = quintic_eval(&c, tau);
                    peak_rate = peak_rate.max(qd.abs());
                    peak_accel = peak_accel.max(qdd.abs());
                }
                limits.check_rate_accel(seg_field, i, peak_rate, peak_accel)?;
                if i < 2 {
                    let mut peak = 0.0_f64;
                    for n in 0..=WAYPOINT_CHECK_SAMPLES {
                        let tau = dur * n as f64 / WAYPOINT_CHECK_SAMPLES as f64;
                        peak = peak.max(quintic_eval(&c, tau).0.abs());
                    }
                    limits.check_angle(seg_field, i, peak)?;
                }
            }
        }
        Ok(())
    }

    /// Builds the spline (no random draw). The spec must have passed [`validate`](Self::validate).
    pub fn instantiate(&self) -> Trajectory {
        Trajectory::Waypoints(WaypointsTrajectory::new(&self.points_rad, &self.times_s))
    }
}

/// One quintic spline segment on [t0, t1]: q(t) = Σ c_n (t − t0)ⁿ.
#[derive(Clone, Copy, Debug, PartialEq)]
struct QuinticSegment {
    t0: f64,
    t1: f64,
    c: [Vec3; 6],
}

/// Concrete waypoint spline (see [`WaypointsSpec`]); the segments are shared (`Arc`) between
/// clones.
///
/// Segment j − 1 on [t_{j−1}, t_j] (Δt = t_j − t_{j−1}, d = p_j − p_{j−1}, v the knot
/// velocities) is q(τ) = Σ_{n=0..5} c_n τⁿ, τ = t − t_{j−1}, the quintic with q, q̇ = v and q̈ = 0
/// at both ends:
///
/// c_0 = p_{j−1},  c_1 = v_{j−1},  c_2 = 0,
/// c_3 = (10d − (6v_{j−1} + 4v_j)Δt) / Δt³,
/// c_4 = (−15d + (8v_{j−1} + 7v_j)Δt) / Δt⁴,
/// c_5 = (6d − 3(v_{j−1} + v_j)Δt) / Δt⁵.
#[derive(Clone, Debug, PartialEq)]
pub struct WaypointsTrajectory {
    segments: Arc<[QuinticSegment]>,
    first: Vec3,
    last: Vec3,
}

impl WaypointsTrajectory {
    /// Builds the spline (inputs as validated by [`WaypointsSpec::validate`]; extra points or
    /// times beyond the shorter list are ignored).
    fn new(points: &[[f64; 3]], times: &[f64]) -> Self {
        let n = points.len().min(times.len());
        let p: Vec<Vec3> = points[..n].iter().map(|p| Vec3::from(*p)).collect();
        let first = p.first().copied().unwrap_or_else(Vec3::zeros);
        let last = p.last().copied().unwrap_or(first);
        let v: Vec<Vec3> = (0..n)
            .map(|j| {
                if j == 0 || j + 1 == n {
                    Vec3::zeros()
                } else {
                    (p[j + 1] - p[j - 1]) / (times[j + 1] - times[j - 1])
                }
            })
            .collect();
        let segments = (1..n)
            .map(|j| {
                let (t0, t1) = (times[j - 1], times[j]);
                let dt = t1 - t0;
                let (p0, p1, v0, v1) = (p[j - 1], p[j], v[j - 1], v[j]);
                let d = p1 - p0;
                let c3 = (d * 10.0 - (v0 * 6.0 + v1 * 4.0) * dt) / dt.powi(3);
                let c4 = (d * -15.0 + (v0 * 8.0 + v1 * 7.0) * dt) / dt.powi(4);
                let c5 = (d * 6.0 - (v0 + v1) * (3.0 * dt)) / dt.powi(5);
                QuinticSegment { t0, t1, c: [p0, v0, Vec3::zeros(), c3, c4, c5] }
            })
            .collect();
        Self { segments, first, last }
    }

    /// The reference at `t` (s): p_0 at rest before t_0, the last point at rest from the final
    /// time on, else the quintic of the segment containing t (found by binary search, O(log n))
    /// and its first two derivatives.
    pub fn sample(&self, t: f64) -> Reference {
        let segs = &self.segments[..];
        match segs.first() {
            Some(s0) if t >= s0.t0 => {}
            _ => return Reference::at_rest(self.first),
        }
        let j = segs.partition_point(|s| s.t1 <= t);
        let Some(seg) = segs.get(j) else {
            return Reference::at_rest(self.last);
        };
        let tau = t - seg.t0;
        let mut r = Reference::at_rest(Vec3::zeros());
        for i in 0..3 {
            let c: [f64; 6] = std::array::from_fn(|n| seg.c[n][i]);
            let (q, qd, qdd) = quintic_eval(&c, tau);
            r.q[i] = q;
            r.qd[i] = qd;
            r.qdd[i] = qdd;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{expect_field, waypoint_spec};
    use super::super::TrajectorySpec;
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn wp(points: Vec<[f64; 3]>, times: Vec<f64>) -> TrajectorySpec {
        TrajectorySpec::Waypoints(WaypointsSpec { points_rad: points, times_s: times })
    }

    #[test]
    fn waypoints_interpolate_and_hold() {
        let spec = waypoint_spec();
        let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(0), &TrajectoryLimits::default());
        let TrajectorySpec::Waypoints(WaypointsSpec { points_rad, times_s }) = &spec else { unreachable!() };
        for (p, &t) in points_rad.iter().zip(times_s) {
            assert!((traj.sample(t).q - Vec3::from(*p)).norm() < 1e-12, "at {t}");
            assert!(traj.sample(t).qdd.norm() < 1e-9, "knot acceleration at {t}");
        }
        assert_eq!(traj.sample(0.0).qd, Vec3::zeros());
        let end = Reference::at_rest(Vec3::new(0.0, 0.0, 2.0));
        assert_eq!(traj.sample(4.5), end);
        assert_eq!(traj.sample(100.0), end);
        // Catmull-Rom velocity at an interior knot.
        let v1 = (Vec3::new(0.5, 0.4, 1.0) - Vec3::zeros()) / 2.5;
        assert!((traj.sample(1.0).qd - v1).norm() < 1e-12);
        // A late start holds the first point.
        let late = wp(vec![[0.2, 0.0, 0.0], [0.0; 3]], vec![1.0, 3.0]);
        let tr =
            late.try_instantiate(&mut ChaCha8Rng::seed_from_u64(0), &TrajectoryLimits::default()).unwrap();
        assert_eq!(tr.sample(0.5), Reference::at_rest(Vec3::new(0.2, 0.0, 0.0)));
    }

    #[test]
    fn invalid_waypoints_are_rejected_with_the_field_named() {
        let l = TrajectoryLimits::default();
        expect_field(&wp(vec![[0.0; 3]], vec![0.0]), &l, "trajectory.points_rad");
        expect_field(&wp(vec![[0.0; 3]; 3], vec![0.0, 1.0]), &l, "trajectory.times_s");
        expect_field(&wp(vec![[0.0; 3]; 3], vec![0.0, 1.0, 1.0]), &l, "trajectory.times_s[2]");
        expect_field(&wp(vec![[0.0; 3]; 2], vec![-1.0, 1.0]), &l, "trajectory.times_s[0]");
        expect_field(&wp(vec![[0.0; 3], [0.0, 1.2, 0.0]], vec![0.0, 1.0]), &l, "trajectory.points_rad[1][1]");
        // Too fast: 0.9 rad in 0.2 s (peak rate 1.875 × 0.9 / 0.2 = 8.4 rad/s) on segment 1.
        expect_field(&wp(vec![[0.0; 3], [0.9, 0.0, 0.0]], vec![0.0, 0.2]), &l, "trajectory.times_s[1]");
        // Overshoot between knots of a spline whose points are all inside the limit: the
        // plateau 0.98 → 0.98 in 0.5 s with knot velocities ±0.392 rad/s peaks near 1.04 rad.
        let overshoot =
            wp(vec![[0.0; 3], [0.98, 0.0, 0.0], [0.98, 0.0, 0.0], [0.0; 3]], vec![0.0, 2.0, 2.5, 4.5]);
        let e = overshoot.validate(&l).unwrap_err();
        assert_eq!(e.field, "trajectory.times_s[2]", "{e}");
        assert!(e.value.contains("angle"), "{e}");
        overshoot.validate(&TrajectoryLimits { angle_rad: 1.05, ..l }).unwrap();
    }
}

//! The observation vector: layout, scaling, encoding and the inverse map the controllers use.
//!
//! | index | component | unit | scaling |
//! |---|---|---|---|
//! | 0–2 | tracking error e = wrap(q_m − q_d) | rad | ÷ `angle_error_rad` |
//! | 3–5 | rate error ė = q̇_m − q̇_d | rad/s | ÷ `rate_error_rad_s` |
//! | 6–7 | measured α (wrapped), β | rad | ÷ `angle_rad` |
//! | 8–9 | sin γ_m, cos γ_m | – | none |
//! | 10–12 | measured rates q̇_m | rad/s | ÷ `rate_rad_s` |
//! | 13–14 | reference α_d (wrapped), β_d | rad | ÷ `angle_rad` |
//! | 15–16 | sin γ_d, cos γ_d | – | none |
//! | 17–19 | reference rates q̇_d | rad/s | ÷ `rate_rad_s` |
//! | 20–22 | reference accelerations q̈_d | rad/s² | ÷ `accel_rad_s2` |
//! | 23–25 | previous action a_{k−1} | – | none (already in [−1, 1]) |
//!
//! Angle differences and α are wrapped to (−π, π]: the kinematics are 2π-periodic in every angle,
//! nothing limits α (only β has a workspace limit), and γ may spin without bound. Every component
//! therefore stays inside [`bounds`].

use serde::{Deserialize, Serialize};

use crate::error::{check_range, ConfigError};
use crate::lanes::math;
use crate::trajectory::Reference;
use crate::Vec3;

/// Length of the observation vector.
pub const OBS_DIM: usize = 26;

/// Version of the observation layout above: bumped whenever a component is added, removed,
/// reordered or changes its meaning or scaling rule, so that a stored learned policy trained on
/// another layout is refused instead of silently fed the wrong inputs (the `policy` crate checks it).
pub const OBS_VERSION: u32 = 1;

/// Names of the observation components, in order (for docs, info dicts and plots).
pub const OBS_NAMES: [&str; OBS_DIM] = [
    "e_alpha",
    "e_beta",
    "e_gamma",
    "ed_alpha",
    "ed_beta",
    "ed_gamma",
    "alpha",
    "beta",
    "sin_gamma",
    "cos_gamma",
    "qd_alpha",
    "qd_beta",
    "qd_gamma",
    "ref_alpha",
    "ref_beta",
    "ref_sin_gamma",
    "ref_cos_gamma",
    "ref_qd_alpha",
    "ref_qd_beta",
    "ref_qd_gamma",
    "ref_qdd_alpha",
    "ref_qdd_beta",
    "ref_qdd_gamma",
    "prev_a_alpha",
    "prev_a_beta",
    "prev_a_gamma",
];

/// Divisors that bring each physical component to order one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationScales {
    /// Scale of the tracking error, rad.
    pub angle_error_rad: f64,
    /// Scale of the rate error, rad/s.
    pub rate_error_rad_s: f64,
    /// Scale of measured and reference α, β, rad.
    pub angle_rad: f64,
    /// Scale of measured and reference rates, rad/s.
    pub rate_rad_s: f64,
    /// Scale of reference accelerations, rad/s².
    pub accel_rad_s2: f64,
}

impl Default for ObservationScales {
    fn default() -> Self {
        Self {
            angle_error_rad: 0.1,
            rate_error_rad_s: 1.0,
            angle_rad: 1.0,
            rate_rad_s: 5.0,
            accel_rad_s2: 50.0,
        }
    }
}

/// Smallest observation scale: a smaller divisor would push in-range components past the f32
/// range (π / 1e-40 is `inf` as f32), while 1e-6 keeps every [`bounds`] below 1e12.
pub const MIN_SCALE: f64 = 1e-6;

impl ObservationScales {
    /// Checks every scale is finite and in [[`MIN_SCALE`], max].
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("angle_error_rad", self.angle_error_rad, MIN_SCALE, 1e3, "rad")?;
        check_range("rate_error_rad_s", self.rate_error_rad_s, MIN_SCALE, 1e3, "rad/s")?;
        check_range("angle_rad", self.angle_rad, MIN_SCALE, 1e3, "rad")?;
        check_range("rate_rad_s", self.rate_rad_s, MIN_SCALE, 1e3, "rad/s")?;
        check_range("accel_rad_s2", self.accel_rad_s2, MIN_SCALE, 1e5, "rad/s²")
    }
}

/// The physical content of an observation, as a controller reads it.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct DecodedObservation {
    /// Tracking error e, rad (wrapped).
    pub e: Vec3,
    /// Rate error ė, rad/s.
    pub ed: Vec3,
    /// Measured angles q_m (γ recovered by atan2, in (−π, π]), rad.
    pub q: Vec3,
    /// Measured rates q̇_m, rad/s.
    pub qd: Vec3,
    /// Reference angles q_d (γ in (−π, π]), rad.
    pub q_ref: Vec3,
    /// Reference rates q̇_d, rad/s.
    pub qd_ref: Vec3,
    /// Reference accelerations q̈_d, rad/s².
    pub qdd_ref: Vec3,
    /// Previous normalized action.
    pub prev_action: Vec3,
}

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_angle(x: f64) -> f64 {
    use std::f64::consts::PI;
    let shifted = x + PI;
    // rem_euclid returns an argument already in [0, 2π) unchanged (fmod is exact): skip the
    // software fmod in that, the common, case (bit-identical).
    let y = if (0.0..2.0 * PI).contains(&shifted) { shifted } else { shifted.rem_euclid(2.0 * PI) } - PI;
    if y == -PI {
        PI
    } else {
        y
    }
}

/// Angular difference a − b wrapped per axis to (−π, π].
#[inline]
pub fn angle_error(a: &Vec3, b: &Vec3) -> Vec3 {
    Vec3::from_fn(|i, _| wrap_angle(a[i] - b[i]))
}

/// Writes the observation of measured (q_m, q̇_m), the reference and the previous action.
pub fn encode(
    out: &mut [f32; OBS_DIM],
    scales: &ObservationScales,
    q_meas: &Vec3,
    qd_meas: &Vec3,
    reference: &Reference,
    prev_action: &Vec3,
) {
    let e = angle_error(q_meas, &reference.q);
    let ed = qd_meas - reference.qd;
    let put = |out: &mut [f32; OBS_DIM], at: usize, v: &Vec3, scale: f64| {
        for i in 0..3 {
            out[at + i] = (v[i] / scale) as f32;
        }
    };
    put(out, 0, &e, scales.angle_error_rad);
    put(out, 3, &ed, scales.rate_error_rad_s);
    out[6] = (wrap_angle(q_meas.x) / scales.angle_rad) as f32;
    out[7] = (q_meas.y / scales.angle_rad) as f32;
    let (s, c) = math::sin_cos(q_meas.z);
    out[8] = s as f32;
    out[9] = c as f32;
    put(out, 10, qd_meas, scales.rate_rad_s);
    out[13] = (wrap_angle(reference.q.x) / scales.angle_rad) as f32;
    out[14] = (reference.q.y / scales.angle_rad) as f32;
    let (s, c) = math::sin_cos(reference.q.z);
    out[15] = s as f32;
    out[16] = c as f32;
    put(out, 17, &reference.qd, scales.rate_rad_s);
    put(out, 20, &reference.qdd, scales.accel_rad_s2);
    put(out, 23, prev_action, 1.0);
}

/// Recovers the physical quantities from an observation: the documented de-scaling. Reads the
/// first [`OBS_DIM`] values of `obs` and panics if there are fewer.
pub fn decode(obs: &[f32], scales: &ObservationScales) -> DecodedObservation {
    decode_angles_if(obs, scales, true, true)
}

/// [`decode`], with the measured angles q (`measured`) and the reference angles q_d
/// (`reference`) recovered only where asked (each γ is an `atan2`); an angle vector left out is
/// NaN. Every recovered field has `decode`'s bits. Panics if `obs` has fewer than [`OBS_DIM`]
/// values.
#[inline]
pub fn decode_angles_if(
    obs: &[f32],
    scales: &ObservationScales,
    measured: bool,
    reference: bool,
) -> DecodedObservation {
    let obs = &obs[..OBS_DIM];
    let v = |at: usize, scale: f64| {
        Vec3::new(f64::from(obs[at]) * scale, f64::from(obs[at + 1]) * scale, f64::from(obs[at + 2]) * scale)
    };
    let angles = |at: usize, needed: bool| {
        if !needed {
            return Vec3::repeat(f64::NAN);
        }
        Vec3::new(
            f64::from(obs[at]) * scales.angle_rad,
            f64::from(obs[at + 1]) * scales.angle_rad,
            f64::from(obs[at + 2]).atan2(f64::from(obs[at + 3])),
        )
    };
    DecodedObservation {
        e: v(0, scales.angle_error_rad),
        ed: v(3, scales.rate_error_rad_s),
        q: angles(6, measured),
        qd: v(10, scales.rate_rad_s),
        q_ref: angles(13, reference),
        qd_ref: v(17, scales.rate_rad_s),
        qdd_ref: v(20, scales.accel_rad_s2),
        prev_action: v(23, 1.0),
    }
}

/// Bounds of every observation component given the reference angle limit, the rate guard and the
/// reference acceleration limit (see [`crate::config::EnvConfig::observation_bounds`]). Wrapped
/// angles are bounded by π; measured β by 1.5·π (the workspace guard ends the episode far
/// earlier); rates by 1.5× the guard, rate errors by 3× (margin for sensor noise).
pub fn bounds(
    scales: &ObservationScales,
    angle_limit_rad: f64,
    rate_limit_rad_s: f64,
    accel_limit_rad_s2: f64,
) -> ([f32; OBS_DIM], [f32; OBS_DIM]) {
    use std::f64::consts::PI;
    let mut high = [0.0f32; OBS_DIM];
    let margin = 1.5;
    let set = |high: &mut [f32; OBS_DIM], at: usize, n: usize, v: f64| {
        high[at..at + n].iter_mut().for_each(|h| *h = v as f32)
    };
    set(&mut high, 0, 3, PI / scales.angle_error_rad);
    set(&mut high, 3, 3, 2.0 * margin * rate_limit_rad_s / scales.rate_error_rad_s);
    set(&mut high, 6, 1, PI / scales.angle_rad);
    set(&mut high, 7, 1, margin * PI / scales.angle_rad);
    set(&mut high, 8, 2, 1.0);
    set(&mut high, 10, 3, margin * rate_limit_rad_s / scales.rate_rad_s);
    set(&mut high, 13, 1, PI / scales.angle_rad);
    set(&mut high, 14, 1, margin * angle_limit_rad / scales.angle_rad);
    set(&mut high, 15, 2, 1.0);
    set(&mut high, 17, 3, margin * rate_limit_rad_s / scales.rate_rad_s);
    set(&mut high, 20, 3, margin * accel_limit_rad_s2 / scales.accel_rad_s2);
    set(&mut high, 23, 3, 1.0);
    (high.map(|h| -h), high)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_in_half_open_interval() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
        assert!((wrap_angle(0.3) - 0.3).abs() < 1e-15);
    }

    #[test]
    fn wrap_fast_path_is_bit_identical() {
        use std::f64::consts::PI;
        let plain = |x: f64| {
            let y = (x + PI).rem_euclid(2.0 * PI) - PI;
            if y == -PI {
                PI
            } else {
                y
            }
        };
        let mut x = -40.0f64;
        while x < 40.0 {
            for v in [x, f64::from_bits(x.to_bits() + 1), -PI + x * 1e-9, PI - x * 1e-9, x * 1e-300] {
                assert_eq!(wrap_angle(v).to_bits(), plain(v).to_bits(), "{v}");
            }
            x += 1.0e-3;
        }
        for v in [0.0, -0.0, PI, -PI, 2.0 * PI, -2.0 * PI, f64::MAX, f64::MIN, 1e-320, -1e-320] {
            assert_eq!(wrap_angle(v).to_bits(), plain(v).to_bits(), "{v}");
        }
        assert!(wrap_angle(f64::NAN).is_nan());
    }

    #[test]
    fn decode_inverts_encode() {
        let scales = ObservationScales::default();
        let reference = Reference {
            q: Vec3::new(0.2, -0.3, 2.5),
            qd: Vec3::new(1.0, -2.0, 3.0),
            qdd: Vec3::new(10.0, 0.0, -5.0),
        };
        let (q, qd, prev) =
            (Vec3::new(0.21, -0.29, 2.52), Vec3::new(1.1, -1.9, 2.9), Vec3::new(0.5, -0.25, 1.0));
        let mut obs = [0.0; OBS_DIM];
        encode(&mut obs, &scales, &q, &qd, &reference, &prev);
        let d = decode(&obs, &scales);
        let close = |a: &Vec3, b: &Vec3| (a - b).norm() < 1e-6 * (1.0 + b.norm());
        assert!(close(&d.e, &(q - reference.q)));
        assert!(close(&d.ed, &(qd - reference.qd)));
        assert!(close(&d.q, &q) && close(&d.qd, &qd) && close(&d.q_ref, &reference.q));
        assert!(
            close(&d.qd_ref, &reference.qd)
                && close(&d.qdd_ref, &reference.qdd)
                && close(&d.prev_action, &prev)
        );
    }
}

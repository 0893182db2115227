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

use std::f64::consts::{PI, TAU};

use serde::{Deserialize, Serialize};

use crate::error::{check_range, ConfigError};
use crate::lanes::{math, Real};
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
    wrap_angles(x)
}

/// [`wrap_angle`] in every lane (a lane's result is the `f64` call's, bit for bit: this is the
/// one implementation).
#[inline(always)]
pub fn wrap_angles<L: Real>(x: L) -> L {
    let shifted = x + L::splat(PI);
    // s.rem_euclid(2π) is r = fmod(s, 2π) (exact), then r + 2π where r < 0. Without the software
    // fmod, and with its bits:
    // - s in [0, 2π): fmod returns s unchanged (the common case);
    // - s in [2π, 4π): fmod returns s − 2π, which the subtraction gives exactly (Sterbenz: 2π/2 ≤
    //   s ≤ 2·2π), the case of an angle past π by less than a turn;
    // - s in [−2π, 0): fmod returns s, and rem_euclid s + 2π, the same addition;
    // - otherwise (further turns, infinities, NaN) the library's rem_euclid, in those lanes only.
    let (zero, tau) = (L::splat(0.0), L::splat(TAU));
    let in_range = L::and(shifted.ge(zero), shifted.lt(tau));
    let reduced = if L::all(in_range) {
        shifted
    } else {
        let above = L::and(shifted.ge(tau), shifted.lt(L::splat(2.0 * TAU)));
        let below = L::and(shifted.ge(-tau), shifted.lt(zero));
        let near = L::select(above, shifted - tau, L::select(below, shifted + tau, shifted));
        if L::all(L::or(in_range, L::or(above, below))) {
            near
        } else {
            shifted
                .map(|s| if (-TAU..2.0 * TAU).contains(&s) { wrap_near_turn(s) } else { s.rem_euclid(TAU) })
        }
    };
    let y = reduced - L::splat(PI);
    L::select(y.ne(L::splat(-PI)), y, L::splat(PI))
}

/// `s.rem_euclid(2π)` for s in [−2π, 4π), without the software fmod (the cases of
/// [`wrap_angles`]).
#[inline(always)]
fn wrap_near_turn(s: f64) -> f64 {
    if s >= TAU {
        s - TAU
    } else if s < 0.0 {
        s + TAU
    } else {
        s
    }
}

/// Angular difference a − b wrapped per axis to (−π, π].
#[inline]
pub fn angle_error(a: &Vec3, b: &Vec3) -> Vec3 {
    Vec3::from_fn(|i, _| wrap_angle(a[i] - b[i]))
}

/// What an observation is made of, per lane: measured angles and rates, the reference and the
/// previous action (the action just applied), each per axis.
#[derive(Clone, Copy, Debug)]
pub struct ObservationInputs<L> {
    /// Measured angles q_m, rad.
    pub q_meas: [L; 3],
    /// Measured rates q̇_m, rad/s.
    pub qd_meas: [L; 3],
    /// Reference angles q_d, rad.
    pub q_ref: [L; 3],
    /// Reference rates q̇_d, rad/s.
    pub qd_ref: [L; 3],
    /// Reference accelerations q̈_d, rad/s².
    pub qdd_ref: [L; 3],
    /// Previous normalized action.
    pub prev_action: [L; 3],
}

/// The observation's components in f64 before their rounding to f32, in every lane (the layout
/// of the module's table). [`encode`] is this with one lane; the batch encodes a lane group at
/// once, and a lane's components are the `f64` call's, bit for bit.
#[inline(always)]
pub fn encode_lanes<L: Real>(scales: &ObservationScales, x: &ObservationInputs<L>) -> [L; OBS_DIM] {
    let mut out = [L::splat(0.0); OBS_DIM];
    let mut put = |at: usize, v: [L; 3], scale: f64| {
        for i in 0..3 {
            out[at + i] = v[i] / L::splat(scale);
        }
    };
    let e = crate::each_axis!(|i| wrap_angles(x.q_meas[i] - x.q_ref[i]));
    put(0, e, scales.angle_error_rad);
    put(3, crate::each_axis!(|i| x.qd_meas[i] - x.qd_ref[i]), scales.rate_error_rad_s);
    put(10, x.qd_meas, scales.rate_rad_s);
    put(17, x.qd_ref, scales.rate_rad_s);
    put(20, x.qdd_ref, scales.accel_rad_s2);
    out[23..26].copy_from_slice(&x.prev_action);
    let angle = L::splat(scales.angle_rad);
    out[6] = wrap_angles(x.q_meas[0]) / angle;
    out[7] = x.q_meas[1] / angle;
    (out[8], out[9]) = math::sin_cos(x.q_meas[2]);
    out[13] = wrap_angles(x.q_ref[0]) / angle;
    out[14] = x.q_ref[1] / angle;
    (out[15], out[16]) = math::sin_cos(x.q_ref[2]);
    out
}

impl ObservationInputs<f64> {
    /// The inputs of one observation.
    #[inline(always)]
    pub fn new(q_meas: &Vec3, qd_meas: &Vec3, reference: &Reference, prev_action: &Vec3) -> Self {
        let axes = |v: &Vec3| [v.x, v.y, v.z];
        Self {
            q_meas: axes(q_meas),
            qd_meas: axes(qd_meas),
            q_ref: axes(&reference.q),
            qd_ref: axes(&reference.qd),
            qdd_ref: axes(&reference.qdd),
            prev_action: axes(prev_action),
        }
    }
}

impl<L: Real> ObservationInputs<L> {
    /// Lane `j`'s inputs.
    #[inline(always)]
    pub fn lane(&self, j: usize) -> ObservationInputs<f64> {
        let lane = |v: &[L; 3]| v.map(|x| x.lane(j));
        ObservationInputs {
            q_meas: lane(&self.q_meas),
            qd_meas: lane(&self.qd_meas),
            q_ref: lane(&self.q_ref),
            qd_ref: lane(&self.qd_ref),
            qdd_ref: lane(&self.qdd_ref),
            prev_action: lane(&self.prev_action),
        }
    }
}

/// [`encode_lanes`]' `components` rounded to f32, lane j of component k at `[k][j]` (`W` is
/// [`Real::LANES`]): the batch rounds a group's observations together, then copies each row.
#[inline(always)]
pub fn round_lanes<const W: usize, L: Real>(components: &[L; OBS_DIM]) -> [[f32; W]; OBS_DIM] {
    const { assert!(W == L::LANES, "one column per lane") };
    let mut rounded = [[0.0; W]; OBS_DIM];
    for (r, c) in rounded.iter_mut().zip(components) {
        for (j, v) in r.iter_mut().enumerate() {
            *v = c.lane(j) as f32;
        }
    }
    rounded
}

/// Writes lane `j` of [`round_lanes`]' result into `out`.
#[inline(always)]
pub fn write_lane<const W: usize>(out: &mut [f32; OBS_DIM], rounded: &[[f32; W]; OBS_DIM], j: usize) {
    for (o, r) in out.iter_mut().zip(rounded) {
        *o = r[j];
    }
}

/// Writes the observation of measured (q_m, q̇_m), the reference and the previous action.
#[inline(always)]
pub fn encode(
    out: &mut [f32; OBS_DIM],
    scales: &ObservationScales,
    q_meas: &Vec3,
    qd_meas: &Vec3,
    reference: &Reference,
    prev_action: &Vec3,
) {
    encode_inputs(out, scales, &ObservationInputs::new(q_meas, qd_meas, reference, prev_action));
}

/// [`encode`] of one observation's gathered inputs.
#[inline(always)]
pub fn encode_inputs(out: &mut [f32; OBS_DIM], scales: &ObservationScales, inputs: &ObservationInputs<f64>) {
    write_lane(out, &round_lanes::<1, f64>(&encode_lanes(scales, inputs)), 0);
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
        // Around the edges of the fast cases: x + π at −2π, 0, 2π and 4π, a hundred doubles either
        // side, and the angles whose sum with π lands on an edge.
        let step = |v: f64, k: i64| f64::from_bits((v.to_bits() as i64 + k) as u64);
        for edge in [-2.0 * TAU, -TAU, 0.0, TAU, 2.0 * TAU, 3.0 * TAU] {
            for k in -100..=100 {
                let v = step(edge - PI, k);
                assert_eq!(wrap_angle(v).to_bits(), plain(v).to_bits(), "{v}");
            }
        }
        assert!(wrap_angle(f64::NAN).is_nan());
        assert!(wrap_angle(f64::INFINITY).is_nan());
    }

    /// A lane group's wrap is each lane's, bit for bit, whichever case each lane takes: in
    /// [−π, π), within a turn above or below, further, infinite or NaN.
    #[test]
    fn lanes_wrap_as_lone_angles() {
        use crate::fingerprint::XorShift;
        use crate::lanes::F64x8;
        let mut rng = XorShift(0x3a9_0001);
        let cases = [0.5, 1.5, 2.5, 40.0];
        for k in 0..20_000usize {
            let x = F64x8::from_fn(|j| match (k + 3 * j) % 23 {
                0 => f64::NAN,
                1 => f64::INFINITY,
                2 => -3.0 * PI,
                3 => 3.0 * PI,
                m => cases[m % 4] * TAU * (2.0 * rng.next_f64() - 1.0),
            });
            let wrapped = wrap_angles(x);
            for j in 0..8 {
                let (got, want) = (wrapped.lane(j), wrap_angle(x.lane(j)));
                assert!(got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()), "{}", x.lane(j));
            }
        }
    }

    /// Lane j holds `rows[j]` (at most [`Real::LANES`] rows); lanes without a row hold zeros.
    fn gather<L: Real>(rows: &[Option<ObservationInputs<f64>>]) -> ObservationInputs<L> {
        debug_assert!(rows.len() <= L::LANES);
        macro_rules! lanes {
            ($field:ident) => {
                crate::each_axis!(|i| L::from_fn(|j| match rows.get(j) {
                    Some(Some(r)) => r.$field[i],
                    _ => 0.0,
                }))
            };
        }
        ObservationInputs {
            q_meas: lanes!(q_meas),
            qd_meas: lanes!(qd_meas),
            q_ref: lanes!(q_ref),
            qd_ref: lanes!(qd_ref),
            qdd_ref: lanes!(qdd_ref),
            prev_action: lanes!(prev_action),
        }
    }

    /// Every lane of a group's encoding (groups of four and of eight) is the lone encoding's,
    /// bit for bit: lanes needing the wrap's fmod or sin/cos's libm fallback mixed with lanes that
    /// do not, NaN and infinities, and lanes without a row (zeros).
    #[test]
    fn lanes_encode_as_lone_observations() {
        use crate::fingerprint::XorShift;
        use crate::lanes::{F64x4, F64x8};
        use std::f64::consts::PI;

        fn check<const W: usize, L: Real>(
            rows: &[Option<ObservationInputs<f64>>],
            scales: &ObservationScales,
        ) {
            let rounded = round_lanes::<W, L>(&encode_lanes(scales, &gather::<L>(rows)));
            for j in 0..W {
                let lone = rows.get(j).copied().flatten().unwrap_or(ObservationInputs {
                    q_meas: [0.0; 3],
                    qd_meas: [0.0; 3],
                    q_ref: [0.0; 3],
                    qd_ref: [0.0; 3],
                    qdd_ref: [0.0; 3],
                    prev_action: [0.0; 3],
                });
                let mut want = [0.0; OBS_DIM];
                write_lane(&mut want, &round_lanes::<1, f64>(&encode_lanes(scales, &lone)), 0);
                let mut got = [0.0; OBS_DIM];
                write_lane(&mut got, &rounded, j);
                assert_eq!(got.map(f32::to_bits), want.map(f32::to_bits), "lane {j} of {W}: {lone:?}");
            }
        }
        let mut rng = XorShift(0x5eed_0b5e_57a7_e000);
        let specials =
            [f64::NAN, f64::INFINITY, -f64::INFINITY, 3.0 * PI + 0.1, -7.0 * PI, 2e6, -0.0, PI, -PI];
        let scales = [
            ObservationScales::default(),
            ObservationScales { angle_rad: 0.7, accel_rad_s2: 3.0, ..Default::default() },
        ];
        for k in 0..3000usize {
            let mut value = |i: usize| {
                let x = 4.0 * rng.next_f64() - 2.0;
                if k.is_multiple_of(3) && (k + i).is_multiple_of(7) {
                    specials[(k / 3 + i) % specials.len()]
                } else {
                    x
                }
            };
            let mut v3 = |at: usize| [value(at), value(at + 1), value(at + 2)];
            let rows: Vec<Option<ObservationInputs<f64>>> = (0..8)
                .map(|j| {
                    (j != k % 9).then(|| ObservationInputs {
                        q_meas: v3(j),
                        qd_meas: v3(j + 3),
                        q_ref: v3(j + 6),
                        qd_ref: v3(j + 9),
                        qdd_ref: v3(j + 12),
                        prev_action: v3(j + 15),
                    })
                })
                .collect();
            let scales = &scales[k % 2];
            check::<4, F64x4>(&rows[..4], scales);
            check::<8, F64x8>(&rows, scales);
            check::<8, F64x8>(&rows[..5], scales);
        }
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

//! Multi-sine generator: a sum of sinusoids per axis plus an optional constant spin on γ.

use std::f64::consts::TAU;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::limits::{
    angle_bound, check_phase, check_scale, check_spin_rate, field_i, field_ik, MAX_FREQUENCY_HZ,
};
use super::{default_true, uniform, unit_scale, Reference, Trajectory, TrajectoryLimits};
use crate::error::{check_positive, check_range, ConfigError};
use crate::lanes::{math, BatchLanes, F64x4, Real, V3};
use crate::Vec3;

/// Most sinusoidal components per axis of a multi-sine.
pub const MAX_COMPONENTS: usize = 4;
// `sample` evaluates the components of an axis as the lanes of one `F64x4`.
const _: () = assert!(MAX_COMPONENTS == <F64x4 as crate::lanes::Real>::LANES);

/// Sum of sinusoids per axis, plus an optional constant spin on γ (JSON `kind`: `multi_sine`):
///
/// q_d,i(t) = o_i + s_i · Σ_k A_ik · sin(2π f_ik t + φ_ik) + [i = γ] · ω_spin · t
///
/// with q̇ and q̈ the exact derivatives ([`MultiSineSpec::sample`]). The amplitude factors
/// s_i and the phases φ_ik may be random ([`MultiSineSpec::instantiate`] gives the draw order);
/// [`MultiSineSpec::validate`] bounds the result for every draw.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MultiSineSpec {
    /// Offsets o (rad). Default 0.
    #[serde(default)]
    pub offset_rad: [f64; 3],
    /// Amplitudes A_ik ≥ 0 (rad), at most [`MAX_COMPONENTS`] per axis; an empty axis stays at
    /// its offset.
    pub amplitude_rad: [Vec<f64>; 3],
    /// Frequencies f_ik in (0, 50] Hz, same counts as `amplitude_rad`.
    pub frequency_hz: [Vec<f64>; 3],
    /// Phases φ_ik (rad); per axis either empty (zeros) or the same count as `amplitude_rad`.
    /// Default empty.
    #[serde(default)]
    pub phase_rad: [Vec<f64>; 3],
    /// Add a uniform random phase to every component. Default true.
    #[serde(default = "default_true")]
    pub random_phase: bool,
    /// Range [lo, hi] of the random per-axis amplitude factor, 0 ≤ lo ≤ hi ≤ 10. Default [1, 1].
    #[serde(default = "unit_scale")]
    pub amplitude_scale: [f64; 2],
    /// Constant spin rate ω_spin added to γ (rad/s). Default 0.
    #[serde(default)]
    pub spin_rate_rad_s: f64,
}

impl MultiSineSpec {
    /// Checks the spec against `limits` (assumed valid: [`super::TrajectorySpec::validate`]
    /// checks them first). With s_max = `amplitude_scale[1]`, ω_ik = 2π f_ik and ΣA the sum over
    /// the components of an axis, the analytic peaks must satisfy
    ///
    /// |o_i| + s_max·Σ_k A_ik ≤ angle (α, β),
    /// s_max·Σ_k A_ik·ω_ik + [i = γ]·|ω_spin| ≤ rate,
    /// s_max·Σ_k A_ik·ω_ik² ≤ accel,
    ///
    /// besides the per-field ranges (counts, frequencies, phases, offsets).
    pub fn validate(&self, limits: &TrajectoryLimits) -> Result<(), ConfigError> {
        let Self {
            offset_rad,
            amplitude_rad,
            frequency_hz,
            phase_rad,
            random_phase: _,
            amplitude_scale,
            spin_rate_rad_s,
        } = self;
        check_scale(amplitude_scale)?;
        check_spin_rate(*spin_rate_rad_s, limits)?;
        let s_max = amplitude_scale[1];
        for i in 0..3 {
            let bound = angle_bound(i, limits);
            check_range(&field_i("offset_rad", i), offset_rad[i], -bound, bound, "rad")?;
            let (amps, freqs, phases) = (&amplitude_rad[i], &frequency_hz[i], &phase_rad[i]);
            if amps.len() > MAX_COMPONENTS {
                return Err(ConfigError::new(
                    field_i("amplitude_rad", i),
                    format!("{} components", amps.len()),
                    format!("at most {MAX_COMPONENTS} components"),
                ));
            }
            if freqs.len() != amps.len() {
                return Err(ConfigError::new(
                    field_i("frequency_hz", i),
                    format!("{} entries", freqs.len()),
                    format!("as many entries as amplitude_rad[{i}] ({})", amps.len()),
                ));
            }
            if !phases.is_empty() && phases.len() != amps.len() {
                return Err(ConfigError::new(
                    field_i("phase_rad", i),
                    format!("{} entries", phases.len()),
                    format!("empty or as many entries as amplitude_rad[{i}] ({})", amps.len()),
                ));
            }
            let (mut sum_a, mut sum_rate, mut sum_accel) = (0.0, 0.0, 0.0);
            for k in 0..amps.len() {
                check_range(&field_ik("amplitude_rad", i, k), amps[k], 0.0, bound, "rad")?;
                check_positive(&field_ik("frequency_hz", i, k), freqs[k], MAX_FREQUENCY_HZ, "Hz")?;
                if let Some(&p) = phases.get(k) {
                    check_phase(&field_ik("phase_rad", i, k), p)?;
                }
                let w = TAU * freqs[k];
                sum_a += amps[k];
                sum_rate += amps[k] * w;
                sum_accel += amps[k] * w * w;
            }
            if i < 2 {
                let peak = offset_rad[i].abs() + s_max * sum_a;
                limits.check_angle(|| field_i("amplitude_rad", i), i, peak)?;
            }
            let spin = if i == 2 { spin_rate_rad_s.abs() } else { 0.0 };
            let (peak_rate, peak_accel) = (s_max * sum_rate + spin, s_max * sum_accel);
            limits.check_rate_accel(|| field_i("frequency_hz", i), i, peak_rate, peak_accel)?;
        }
        Ok(())
    }

    /// Draws the random parameters and returns the concrete trajectory. Draws, per axis α, β, γ:
    /// the amplitude factor `s_i ~ U[amplitude_scale[0], amplitude_scale[1]]` (always one draw),
    /// then for each component k the phase `φ_ik = phase_rad[i][k] + U[0, 2π)` when
    /// `random_phase` (else `φ_ik = phase_rad[i][k]`, no draw). The spec must have passed
    /// [`validate`](Self::validate).
    pub fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R) -> Trajectory {
        let mut traj = MultiSineTrajectory { scale: [0.0; 3], phase: [[0.0; MAX_COMPONENTS]; 3] };
        for i in 0..3 {
            traj.scale[i] = uniform(rng, self.amplitude_scale[0], self.amplitude_scale[1]);
            for k in 0..self.components(i) {
                let base = self.phase_rad[i].get(k).copied().unwrap_or(0.0);
                let random = if self.random_phase { uniform(rng, 0.0, TAU) } else { 0.0 };
                traj.phase[i][k] = base + random;
            }
        }
        Trajectory::MultiSine(traj)
    }

    /// Components on axis `i`: as many as amplitudes and frequencies, at most [`MAX_COMPONENTS`]
    /// (a validated spec has equal counts within the bound).
    #[inline]
    fn components(&self, i: usize) -> usize {
        self.amplitude_rad[i].len().min(self.frequency_hz[i].len()).min(MAX_COMPONENTS)
    }

    /// ω_ik = 2π f_ik of component `k` < [`components`](Self::components)`(i)` of axis `i`.
    #[inline(always)]
    fn omega(&self, i: usize, k: usize) -> f64 {
        TAU * self.frequency_hz[i][k]
    }

    /// The reference of episode `m` (drawn by [`instantiate`](Self::instantiate)) at `t` (s),
    /// with a_ik = s_i·A_ik and ω_ik = 2π f_ik:
    ///
    /// q_i = o_i + Σ_k a_ik sin(ω_ik t + φ_ik) + [i = γ]·ω_spin·t,
    /// q̇_i = Σ_k a_ik ω_ik cos(ω_ik t + φ_ik) + [i = γ]·ω_spin,
    /// q̈_i = −Σ_k a_ik ω_ik² sin(ω_ik t + φ_ik).
    pub fn sample(&self, m: &MultiSineTrajectory, t: f64) -> Reference {
        let mut q = Vec3::from(self.offset_rad);
        let mut qd = Vec3::zeros();
        let mut qdd = Vec3::zeros();
        for i in 0..3 {
            // The components of one axis are the lanes of one sin/cos call (0 in the lanes past
            // them, whose results are not used).
            let (n, phase) = (self.components(i), &m.phase[i]);
            let w = |k: usize| if k < n { self.omega(i, k) } else { 0.0 };
            let (sines, cosines) = math::sin_cos(F64x4(std::array::from_fn(|k| w(k) * t + phase[k])));
            for k in 0..n {
                let (a, w) = (m.scale[i] * self.amplitude_rad[i][k], self.omega(i, k));
                let (s, c) = (sines.0[k], cosines.0[k]);
                q[i] += a * s;
                qd[i] += a * w * c;
                qdd[i] -= a * w * w * s;
            }
        }
        q[2] += self.spin_rate_rad_s * t;
        qd[2] += self.spin_rate_rad_s;
        Reference { q, qd, qdd }
    }
}

/// The random draws of one multi-sine episode ([`MultiSineSpec::instantiate`]): the amplitude
/// factor s_i of every axis and the phases φ_ik. Everything else (offsets, amplitudes A_ik,
/// frequencies, spin) is the spec's, which samples it ([`MultiSineSpec::sample`]): an environment
/// keeps 120 bytes per episode instead of a copy of its configuration's tables.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultiSineTrajectory {
    scale: [f64; 3],
    /// φ_ik; 0 past an axis' components.
    phase: [[f64; MAX_COMPONENTS]; 3],
}

/// The multi-sines of a lane group, one episode per lane, all of one spec
/// ([`MultiSineLanes::gather`]), sampled together: component k of axis i of every lane is one
/// lane of a single sin/cos call. Each lane gives the bits of [`MultiSineSpec::sample`] (the same
/// element-wise operations in the same order; test), for any lane type `L`.
#[derive(Clone, Copy, Debug)]
pub struct MultiSineLanes<'a, L: Real = BatchLanes> {
    spec: &'a MultiSineSpec,
    /// s_i per lane.
    scale: V3<L>,
    /// φ_ik per lane.
    phase: [[L; MAX_COMPONENTS]; 3],
}

/// A reference per lane (see [`Reference`]).
#[derive(Clone, Copy, Debug)]
pub struct ReferenceLanes<L: Real = BatchLanes> {
    /// q_d, rad.
    pub q: V3<L>,
    /// q̇_d, rad/s.
    pub qd: V3<L>,
    /// q̈_d, rad/s².
    pub qdd: V3<L>,
}

impl<L: Real> ReferenceLanes<L> {
    /// Lane `j`'s reference.
    #[inline(always)]
    pub fn lane(&self, j: usize) -> Reference {
        let v = |x: &V3<L>| Vec3::new(x[0].lane(j), x[1].lane(j), x[2].lane(j));
        Reference { q: v(&self.q), qd: v(&self.qd), qdd: v(&self.qdd) }
    }
}

impl<'a, L: Real> MultiSineLanes<'a, L> {
    /// The episodes `lanes[j]` of `spec` in lane j. Panics unless there is one per lane.
    #[inline(always)]
    pub fn gather(spec: &'a MultiSineSpec, lanes: &[&MultiSineTrajectory]) -> Self {
        assert_eq!(lanes.len(), L::LANES, "one episode per lane");
        Self::gather_with(spec, |j| lanes[j])
    }

    /// The episodes `episode(j)` of `spec` in lane j, for every lane j.
    #[inline(always)]
    pub fn gather_with<'t>(
        spec: &'a MultiSineSpec,
        episode: impl Fn(usize) -> &'t MultiSineTrajectory,
    ) -> Self {
        let zero = L::splat(0.0);
        let (mut scale, mut phase) = ([zero; 3], [[zero; MAX_COMPONENTS]; 3]);
        for j in 0..L::LANES {
            let m = episode(j);
            for i in 0..3 {
                scale[i].set_lane(j, m.scale[i]);
                for (p, v) in phase[i].iter_mut().zip(&m.phase[i]) {
                    p.set_lane(j, *v);
                }
            }
        }
        MultiSineLanes { spec, scale, phase }
    }

    /// The references at `t` (s, per lane): [`MultiSineSpec::sample`] in every lane.
    #[inline(always)]
    pub fn sample(&self, t: L) -> ReferenceLanes<L> {
        let spec = self.spec;
        let zero = L::splat(0.0);
        let o = spec.offset_rad;
        let mut q = [L::splat(o[0]), L::splat(o[1]), L::splat(o[2])];
        let (mut qd, mut qdd) = ([zero; 3], [zero; 3]);
        for i in 0..3 {
            for k in 0..spec.components(i) {
                let w = L::splat(spec.omega(i, k));
                let a = self.scale[i] * L::splat(spec.amplitude_rad[i][k]);
                let (s, c) = math::sin_cos(w * t + self.phase[i][k]);
                q[i] = q[i] + a * s;
                qd[i] = qd[i] + a * w * c;
                qdd[i] = qdd[i] - a * w * w * s;
            }
        }
        let spin = L::splat(spec.spin_rate_rad_s);
        q[2] = q[2] + spin * t;
        qd[2] = qd[2] + spin;
        ReferenceLanes { q, qd, qdd }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::expect_field;
    use super::super::{preset_multi_sine, TrajectorySpec};
    use super::*;
    use crate::lanes::WIDTH;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The `multi_sine` preset's spec, modified by `edit`.
    fn edited(edit: impl FnOnce(&mut MultiSineSpec)) -> TrajectorySpec {
        let mut spec = preset_multi_sine();
        edit(&mut spec);
        TrajectorySpec::MultiSine(spec)
    }

    #[test]
    fn invalid_multi_sines_are_rejected_with_the_field_named() {
        let l = TrajectoryLimits::default();
        let cases: [(&str, TrajectorySpec); 12] = [
            ("trajectory.amplitude_rad[1]", edited(|s| s.amplitude_rad[1][0] = 0.9)),
            ("trajectory.amplitude_rad[0][1]", edited(|s| s.amplitude_rad[0][1] = -0.1)),
            ("trajectory.frequency_hz[2]", edited(|s| s.frequency_hz[2][1] = 3.0)),
            (
                "trajectory.frequency_hz[0]",
                edited(|s| {
                    s.frequency_hz[0].pop();
                }),
            ),
            ("trajectory.frequency_hz[0][0]", edited(|s| s.frequency_hz[0][0] = f64::NAN)),
            ("trajectory.phase_rad[1]", edited(|s| s.phase_rad[1] = vec![0.0])),
            ("trajectory.amplitude_rad[0]", edited(|s| s.offset_rad[0] = 0.5)),
            ("trajectory.offset_rad[1]", edited(|s| s.offset_rad[1] = -1.5)),
            ("trajectory.amplitude_scale[1]", edited(|s| s.amplitude_scale = [1.0, 0.5])),
            // The spin adds to γ's peak rate, blamed on γ's frequencies ...
            ("trajectory.frequency_hz[2]", edited(|s| s.spin_rate_rad_s = 4.5)),
            // ... unless it alone exceeds the rate limit.
            ("trajectory.spin_rate_rad_s", edited(|s| s.spin_rate_rad_s = 6.0)),
            (
                "trajectory.amplitude_rad[0]",
                edited(|s| {
                    s.amplitude_rad[0] = vec![0.01; 5];
                    s.frequency_hz[0] = vec![0.1; 5];
                }),
            ),
        ];
        for (field, spec) in &cases {
            expect_field(spec, &l, field);
        }
    }

    #[test]
    fn omitted_fields_take_their_defaults() {
        let spec: TrajectorySpec = serde_json::from_str(
            r#"{"kind": "multi_sine", "amplitude_rad": [[0.3], [0.2], []], "frequency_hz": [[0.5], [0.4], []]}"#,
        )
        .unwrap();
        let TrajectorySpec::MultiSine(m) = &spec else { panic!("{spec:?}") };
        assert!(m.random_phase);
        assert_eq!((m.amplitude_scale, m.spin_rate_rad_s, m.offset_rad), ([1.0, 1.0], 0.0, [0.0; 3]));
        assert_eq!(m.phase_rad, [vec![], vec![], vec![]] as [Vec<f64>; 3]);
        spec.validate(&TrajectoryLimits::default()).unwrap();
    }

    #[test]
    fn a_lane_group_samples_each_lanes_multi_sine_bit_for_bit() {
        use rand::RngExt;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            // 0 to 4 components per axis, random phases, amplitude factors and spin; a different
            // episode of the spec in every lane, each at its own time.
            let counts: [usize; 3] = std::array::from_fn(|_| rng.random_range(0..=MAX_COMPONENTS));
            let spec = MultiSineSpec {
                offset_rad: [rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), -0.0],
                amplitude_rad: counts.map(|n| (0..n).map(|k| 0.02 / (k + 1) as f64).collect()),
                frequency_hz: counts.map(|n| (0..n).map(|k| 0.1 + 0.37 * k as f64).collect()),
                phase_rad: [vec![], vec![], vec![]],
                random_phase: true,
                amplitude_scale: [0.5, 1.5],
                spin_rate_rad_s: if rng.random_range(0..2) == 0 { 0.0 } else { rng.random_range(-1.0..1.0) },
            };
            let episodes: [MultiSineTrajectory; WIDTH] =
                std::array::from_fn(|_| match spec.instantiate(&mut rng) {
                    Trajectory::MultiSine(m) => m,
                    other => panic!("{other:?}"),
                });
            let t = BatchLanes::from_fn(|_| rng.random_range(0.0..100.0));
            let refs = episodes.each_ref();
            let lanes = MultiSineLanes::gather(&spec, &refs).sample(t);
            // The same group as two halves of four lanes (how groups run without 512-bit vectors).
            let half = |h: usize| {
                let t = F64x4::from_fn(|j| t.0[4 * h + j]);
                MultiSineLanes::<F64x4>::gather(&spec, &refs[4 * h..4 * h + 4]).sample(t)
            };
            let halves = [half(0), half(1)];
            for (j, m) in episodes.iter().enumerate() {
                let single = spec.sample(m, t.0[j]);
                for lane in [lanes.lane(j), halves[j / 4].lane(j % 4)] {
                    for (a, b) in [(single.q, lane.q), (single.qd, lane.qd), (single.qdd, lane.qdd)] {
                        for i in 0..3 {
                            assert_eq!(a[i].to_bits(), b[i].to_bits(), "lane {j} axis {i}: {a:?} vs {b:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn deterministic_multi_sine_follows_its_equation() {
        let spec = MultiSineSpec {
            offset_rad: [0.1, -0.1, 0.0],
            amplitude_rad: [vec![0.2, 0.1], vec![0.3], vec![]],
            frequency_hz: [vec![0.5, 1.0], vec![0.25], vec![]],
            phase_rad: [vec![0.3, 0.0], vec![], vec![]],
            random_phase: false,
            amplitude_scale: [0.5, 0.5],
            spin_rate_rad_s: 1.5,
        };
        let Trajectory::MultiSine(traj) = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(0)) else {
            panic!()
        };
        for t in [0.0, 0.4, 1.7] {
            let r = spec.sample(&traj, t);
            let alpha = 0.1 + 0.5 * (0.2 * (TAU * 0.5 * t + 0.3).sin() + 0.1 * (TAU * t).sin());
            let beta = -0.1 + 0.5 * 0.3 * (TAU * 0.25 * t).sin();
            assert!((r.q - Vec3::new(alpha, beta, 1.5 * t)).norm() < 1e-12, "{t}: {:?}", r.q);
            assert_eq!((r.qd[2], r.qdd[2]), (1.5, 0.0));
        }
    }
}

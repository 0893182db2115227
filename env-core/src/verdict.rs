//! A step's verdict after the plant, in every lane of a group: why the episode ends (if it does),
//! the true tracking error and the reward.
//!
//! From the plant state (q, q̇) after the step, the reference (q_d, q̇_d) at the time after it, the
//! action a_k just applied and the one before, a_{k−1}:
//!
//! | quantity | definition |
//! |---|---|
//! | termination | `non_finite` if a component of q or q̇ is not finite or some abs(q̇ᵢ) > [`DIVERGED_RATE_RAD_S`]; else `workspace` if abs(β) > `workspace_beta_rad`; else `rate_limit` if some abs(q̇ᵢ) > `max_rate_rad_s`; else none |
//! | e | wrap(q − q_d) per axis, in (−π, π] ([`wrap_angles`]) |
//! | ė | q̇ − q̇_d |
//! | reward terms | [`RewardWeights::terms_lanes`](crate::reward::RewardWeights::terms_lanes); after a `non_finite` state the penalty alone |
//! | reward | the sum of the terms, in the order of [`RewardTerms::NAMES`] |
//!
//! [`Env::step`](crate::env::Env::step) computes it with one lane (`f64`); the batch for a lane
//! group at once. It is one implementation, so a lane's verdict is the single environment's, bit
//! for bit (a NaN's sign and payload aside, which Rust leaves unspecified: NaN actions or
//! references only).

use crate::config::EnvConfig;
use crate::env::{Termination, DIVERGED_RATE_RAD_S};
use crate::lanes::{Real, V3};
use crate::observation::wrap_angles;
use crate::reward::RewardTerms;

/// What a step's verdict is judged on, per lane.
#[derive(Clone, Copy, Debug)]
pub(crate) struct VerdictInputs<L: Real> {
    /// Plant angles q after the step, rad.
    pub q: V3<L>,
    /// Plant rates q̇ after the step, rad/s.
    pub qd: V3<L>,
    /// Reference angles q_d at the time after the step, rad.
    pub q_ref: V3<L>,
    /// Reference rates q̇_d, rad/s.
    pub qd_ref: V3<L>,
    /// The normalized action just applied.
    pub action: V3<L>,
    /// The normalized action of the step before (zero at an episode's first step).
    pub prev_action: V3<L>,
}

/// A step's verdict, per lane ([`verdict_lanes`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct VerdictLanes<L: Real> {
    /// [`Termination::code`] (0: none), as a float.
    pub code: L,
    /// The true tracking error e, rad.
    pub e: V3<L>,
    /// The reward terms, in the order of [`RewardTerms::NAMES`].
    pub terms: [L; 5],
    /// Their sum.
    pub reward: L,
}

/// One environment's verdict: a lane of [`VerdictLanes`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Verdict {
    /// Why the episode ends at this step, if it does.
    pub termination: Option<Termination>,
    /// The reward terms.
    pub terms: RewardTerms,
    /// The reward.
    pub reward: f64,
}

/// The verdict of every lane's step under `config` (the table of the module).
#[inline(always)]
pub(crate) fn verdict_lanes<L: Real>(config: &EnvConfig, x: &VerdictInputs<L>) -> VerdictLanes<L> {
    let splat = L::splat;
    let [qd0, qd1, qd2] = x.qd.map(L::abs);
    // `ge`, `lt` and `gt` are false for NaN: a NaN fails `finite`.
    let finite = |v: L| v.abs().lt(splat(f64::INFINITY));
    let below_diverged = |a: L| splat(DIVERGED_RATE_RAD_S).ge(a);
    let ok = L::and(
        L::and(L::and(finite(x.q[0]), finite(x.q[1])), L::and(finite(x.q[2]), finite(x.qd[0]))),
        L::and(
            L::and(finite(x.qd[1]), finite(x.qd[2])),
            L::and(below_diverged(qd0), L::and(below_diverged(qd1), below_diverged(qd2))),
        ),
    );
    let workspace = x.q[1].abs().gt(splat(config.workspace_beta_rad));
    let max_rate = splat(config.max_rate_rad_s);
    let rate = L::or(qd0.gt(max_rate), L::or(qd1.gt(max_rate), qd2.gt(max_rate)));
    let code_of = |t: Termination| splat(f64::from(Termination::code(Some(t))));
    let code = L::select(
        ok,
        L::select(
            workspace,
            code_of(Termination::Workspace),
            L::select(rate, code_of(Termination::RateLimit), splat(0.0)),
        ),
        code_of(Termination::NonFinite),
    );
    let terminated = code.ne(splat(0.0));
    let e = crate::each_axis!(|i| wrap_angles(x.q[i] - x.q_ref[i]));
    let ed = crate::each_axis!(|i| x.qd[i] - x.qd_ref[i]);
    let judged =
        config.reward.terms_lanes(&config.observation, &e, &ed, &x.action, &x.prev_action, terminated);
    // After a non-finite state the reward is the penalty alone (its errors mean nothing).
    let terms = [0, 1, 2, 3].map(|k| L::select(ok, judged[k], splat(0.0)));
    let terms = [terms[0], terms[1], terms[2], terms[3], judged[4]];
    let reward = terms[0] + terms[1] + terms[2] + terms[3] + terms[4];
    VerdictLanes { code, e, terms, reward }
}

impl<L: Real> VerdictLanes<L> {
    /// Lane `j`'s verdict.
    #[inline(always)]
    pub(crate) fn lane(&self, j: usize) -> Verdict {
        let t = self.terms.map(|v| v.lane(j));
        Verdict {
            termination: Termination::from_code(self.code.lane(j) as u8),
            terms: RewardTerms {
                tracking: t[0],
                rate: t[1],
                effort: t[2],
                smoothness: t[3],
                termination: t[4],
            },
            reward: self.reward.lane(j),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fingerprint::XorShift;
    use crate::lanes::{F64x4, F64x8};
    use crate::observation::angle_error;
    use crate::plant::PlantState;
    use crate::Vec3;

    /// The verdict as written with nalgebra, independently of the lanes: `PlantState::is_finite`,
    /// `amax`, `norm_squared` and the scalar angle wrap.
    fn reference_verdict(
        config: &EnvConfig,
        x: &VerdictInputs<f64>,
    ) -> (Option<Termination>, Vec3, RewardTerms) {
        let v = |a: [f64; 3]| Vec3::from(a);
        let state = PlantState::at(v(x.q), v(x.qd));
        let termination = if !state.is_finite() || state.qd.amax() > DIVERGED_RATE_RAD_S {
            Some(Termination::NonFinite)
        } else if state.q.y.abs() > config.workspace_beta_rad {
            Some(Termination::Workspace)
        } else if state.qd.amax() > config.max_rate_rad_s {
            Some(Termination::RateLimit)
        } else {
            None
        };
        let (w, s) = (&config.reward, &config.observation);
        let e = angle_error(&state.q, &v(x.q_ref));
        let ed = state.qd - v(x.qd_ref);
        let (action, prev) = (v(x.action), v(x.prev_action));
        let penalty = if termination.is_some() { -w.termination_penalty } else { 0.0 };
        let terms = if termination == Some(Termination::NonFinite) {
            RewardTerms { termination: penalty, ..RewardTerms::default() }
        } else {
            RewardTerms {
                tracking: -w.tracking * (e / s.angle_error_rad).norm_squared(),
                rate: -w.rate * (ed / s.rate_error_rad_s).norm_squared(),
                effort: -w.effort * action.norm_squared(),
                smoothness: -w.smoothness * (action - prev).norm_squared(),
                termination: penalty,
            }
        };
        (termination, e, terms)
    }

    /// The bits of `x`, one for every NaN: Rust leaves the sign and payload of an operation's NaN
    /// unspecified, and LLVM may swap the operands of a lane's sum (NaN inputs only: a NaN action
    /// or reference).
    fn canonical(x: f64) -> u64 {
        if x.is_nan() {
            f64::NAN.to_bits()
        } else {
            x.to_bits()
        }
    }

    /// Lane `j` of `v`: its error, terms, reward and termination, NaNs made one.
    fn bits<L: Real>(v: &VerdictLanes<L>, j: usize) -> ([u64; 3], [u64; 5], u64, Option<Termination>) {
        let one = v.lane(j);
        let e = [0, 1, 2].map(|i| canonical(v.e[i].lane(j)));
        (e, one.terms.to_array().map(canonical), canonical(one.reward), one.termination)
    }

    /// Every lane of groups of four and eight judges as the one-lane call, bit for bit, and the
    /// one-lane call as the nalgebra formulation: states inside and at the limits, past the
    /// workspace, the rate guard and the divergence bound, NaN and infinite components.
    #[test]
    fn lanes_judge_as_lone_steps_and_as_nalgebra() {
        let config = EnvConfig::preset("uncertain").unwrap();
        let (beta, rate) = (config.workspace_beta_rad, config.max_rate_rad_s);
        let specials = [
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            beta,
            -beta,
            beta * (1.0 + 1e-15),
            rate,
            -rate * (1.0 + 1e-15),
            DIVERGED_RATE_RAD_S,
            -DIVERGED_RATE_RAD_S * 1.5,
            7.0 * std::f64::consts::PI,
            -0.0,
        ];
        let mut rng = XorShift(0x7e4d_1c70_0000_0001);
        let mut seen = [0usize; 4];
        for k in 0..4000usize {
            let mut value = |i: usize, scale: f64| {
                if (k + i).is_multiple_of(11) {
                    specials[(k + i) % specials.len()]
                } else {
                    scale * (2.0 * rng.next_f64() - 1.0)
                }
            };
            let rows: Vec<VerdictInputs<f64>> = (0..8)
                .map(|j| {
                    let mut v3 = |at: usize, scale: f64| {
                        [value(8 * j + at, scale), value(8 * j + at + 1, scale), value(8 * j + at + 2, scale)]
                    };
                    VerdictInputs {
                        q: v3(0, 1.5),
                        qd: v3(3, 60.0),
                        q_ref: v3(6, 1.5),
                        qd_ref: v3(9, 5.0),
                        action: v3(12, 1.0),
                        prev_action: v3(15, 1.0),
                    }
                })
                .collect();
            for x in &rows {
                let lone_lanes = verdict_lanes::<f64>(&config, x);
                let lone = lone_lanes.lane(0);
                let (termination, e, terms) = reference_verdict(&config, x);
                seen[usize::from(Termination::code(termination))] += 1;
                assert_eq!(lone.termination, termination, "{x:?}");
                assert_eq!(lone.terms.to_array().map(canonical), terms.to_array().map(canonical), "{x:?}");
                assert_eq!(canonical(lone.reward), canonical(terms.total()), "{x:?}");
                if termination != Some(Termination::NonFinite) {
                    assert_eq!(lone_lanes.e.map(canonical), <[f64; 3]>::from(e).map(canonical));
                }
            }
            fn group<L: Real>(rows: &[VerdictInputs<f64>]) -> VerdictInputs<L> {
                let lanes = |f: fn(&VerdictInputs<f64>) -> [f64; 3]| {
                    crate::each_axis!(|i| L::from_fn(|j| f(&rows[j])[i]))
                };
                VerdictInputs {
                    q: lanes(|r| r.q),
                    qd: lanes(|r| r.qd),
                    q_ref: lanes(|r| r.q_ref),
                    qd_ref: lanes(|r| r.qd_ref),
                    action: lanes(|r| r.action),
                    prev_action: lanes(|r| r.prev_action),
                }
            }
            let eight = verdict_lanes(&config, &group::<F64x8>(&rows));
            let four = verdict_lanes(&config, &group::<F64x4>(&rows[4..]));
            for (j, row) in rows.iter().enumerate() {
                let lone = verdict_lanes::<f64>(&config, row);
                assert_eq!(bits(&eight, j), bits(&lone, 0), "lane {j} of 8: {row:?}");
                if j >= 4 {
                    assert_eq!(bits(&four, j - 4), bits(&lone, 0), "lane {} of 4: {row:?}", j - 4);
                }
            }
        }
        // Every kind of verdict occurred.
        assert!(seen.iter().all(|&n| n > 50), "{seen:?}");
    }
}

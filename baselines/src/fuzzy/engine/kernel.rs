//! The max-min / centroid kernel of [`MamdaniEngine::infer`]: the paper's configuration
//! (AND = min, max-min aggregation, centroid) on ladder inputs ([`TermLadder`]), with the
//! general path's bits.
//!
//! Per call: the two terms per input that can fire ([`TermLadder::fuzzify_pair`]: every other
//! degree is not positive, and the general path skips those), their four rules `r` with
//! strengths `w_r = min(μ_x, μ_y)` (+0.0 where a degree is not positive: a rule the general path
//! skips), and the aggregate
//!
//! ```text
//! μ(u_p) = max_r min(w_r, μ_{k_r}(u_p))
//! ```
//!
//! over a fixed window of `span` points per output term `k` (its support, and beside it the
//! term's own zeros) in a buffer that starts at +0.0, then the general [`centroid`] of it.
//!
//! **Why the bits are the general path's.** Every value that enters a min or a max here is
//! +0.0 or positive, never −0.0 or NaN: the output degrees `μ_k(u_p)` are checked once, at
//! construction, the strengths are positive or +0.0, and so are the aggregate's entries (they
//! start at +0.0). On such values min and max return one of their operands, and which one does
//! not depend on the order, so `max_r min(w_r, m) = max_k min(W_k, m)` with
//! `W_k = max_{r → k} w_r` (the general path's grouping) in any order, bit for bit; a +0.0
//! strength or a window point outside the term's support (+0.0) changes no entry (`max(g, +0.0)
//! = g` for `g ≥ +0.0`); and a point that no fired term covers stays +0.0 in both paths. When no
//! rule fires the aggregate is all +0.0 and the centroid gives 0.0, the general result.

use super::{Aggregation, And, MamdaniEngine};
use crate::fuzzy::defuzz::{centroid, Defuzzifier};
use crate::fuzzy::ladder::TermLadder;
use crate::fuzzy::MAX_TERMS;

/// Most output points the kernel takes (its stack buffer, as the engine's for small universes).
const POINTS: usize = 32;

/// The precomputed tables of the kernel (built by [`MaxMinCentroid::of`]).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct MaxMinCentroid {
    x: TermLadder,
    y: TermLadder,
    /// Output-term index of rule `(i, j)` at `i · MAX_TERMS + j`.
    rules: [u8; MAX_TERMS * MAX_TERMS],
    /// Number of output points `n`.
    n: usize,
    /// The output universe `u_p` in slots `0 … n−1`.
    universe: [f64; POINTS],
    /// Points per window: the widest support of an output term.
    span: usize,
    /// First point of each output term's window, at most `n − span`.
    start: [usize; MAX_TERMS],
    /// `μ_k(u_{start_k + t})` at `[k][t]`, `t < span`.
    window: [[f64; POINTS]; MAX_TERMS],
}

impl MaxMinCentroid {
    /// The kernel of `engine`, or `None` when its configuration is not the kernel's: AND = min,
    /// max-min, centroid, both inputs ladders, at most 32 output points, output degrees that are
    /// +0.0 or positive (never −0.0 or NaN).
    pub(super) fn of(engine: &MamdaniEngine) -> Option<Self> {
        let configured = engine.and_op == And::Min
            && engine.aggregation == Aggregation::MaxMin
            && engine.defuzz == Defuzzifier::Centroid;
        let (x, y) = (TermLadder::of(&engine.input_x)?, TermLadder::of(&engine.input_y)?);
        let n = engine.universe.len();
        let signed = engine.out_mu.iter().all(|m| m.is_sign_positive() && !m.is_nan());
        if !(configured && n <= POINTS && signed) {
            return None;
        }
        let mut rules = [0u8; MAX_TERMS * MAX_TERMS];
        for (i, j, k) in engine.rules.iter() {
            rules[i * MAX_TERMS + j] = u8::try_from(k).ok()?;
        }
        let mut universe = [0.0; POINTS];
        universe[..n].copy_from_slice(&engine.universe);
        let span = engine.out_support.iter().map(|&(lo, hi)| hi - lo + 1).max()?;
        let mut start = [0usize; MAX_TERMS];
        let mut window = [[0.0; POINTS]; MAX_TERMS];
        for (k, &(lo, _)) in engine.out_support.iter().enumerate() {
            start[k] = lo.min(n - span);
            window[k][..span].copy_from_slice(&engine.out_mu[k * n + start[k]..k * n + start[k] + span]);
        }
        Some(Self { x, y, rules, n, universe, span, start, window })
    }

    /// `u*(x, y)` for inputs that are not NaN (the engine answers NaN itself); no allocation.
    #[inline]
    pub(super) fn infer(&self, x: f64, y: f64) -> f64 {
        let (i, mx) = self.x.fuzzify_pair(x);
        let (j, my) = self.y.fuzzify_pair(y);
        let span = self.span;
        let mut agg = [0.0; POINTS];
        for (di, &a) in mx.iter().enumerate() {
            for (dj, &b) in my.iter().enumerate() {
                // The general path fires a rule only when both degrees are positive.
                let w = if a > 0.0 && b > 0.0 { min_of(a, b) } else { 0.0 };
                let k = usize::from(self.rules[(i + di) * MAX_TERMS + j + dj]);
                let s = self.start[k];
                for (g, &m) in agg[s..s + span].iter_mut().zip(&self.window[k][..span]) {
                    *g = max_of(*g, min_of(w, m));
                }
            }
        }
        centroid(&self.universe[..self.n], &agg[..self.n])
    }
}

/// `min(a, b)` of two values that are +0.0 or positive (one `minsd`; [`f64::min`] adds NaN
/// handling that cannot apply here).
#[inline]
fn min_of(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// `max(a, b)` of two values that are +0.0 or positive (see [`min_of`]).
#[inline]
fn max_of(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

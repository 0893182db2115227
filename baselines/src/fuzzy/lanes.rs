//! Fuzzy inference on lanes: four independent evaluations (a controller's three axes, one lane
//! spare) in the lanes of an [`F64x4`], each lane with exactly the scalar path's bits.
//!
//! Everything here is element-wise IEEE-754 arithmetic, comparisons and bitwise blends (no fused
//! multiply-add: Rust does not contract `a * b + c`), so a lane computes what the scalar code
//! computes whatever the instruction set (see [`env_core::lanes`]). The point is throughput:
//! the divisions and the centroid's sums of the lanes run in one vector instruction each, and no
//! branch depends on a lane's value.

use env_core::lanes::{F64x4, M64x4, Real};

use super::membership::{MembershipFunction, Shoulder};
use super::MAX_TERMS;

/// Lanes per evaluation.
pub const LANES: usize = 4;

/// The lane mask of `f(l)` per lane.
#[inline(always)]
fn mask(f: impl Fn(usize) -> bool) -> M64x4 {
    M64x4(std::array::from_fn(|l| if f(l) { u64::MAX } else { 0 }))
}

/// Lane-wise `min(a, b)` of values that are +0.0 or positive (`minpd`: no NaN handling needed).
#[inline(always)]
pub fn min_of(a: F64x4, b: F64x4) -> F64x4 {
    F64x4::from_fn(|l| if a.0[l] < b.0[l] { a.0[l] } else { b.0[l] })
}

/// Lane-wise `max(a, b)` of values that are +0.0 or positive (`maxpd`).
#[inline(always)]
pub fn max_of(a: F64x4, b: F64x4) -> F64x4 {
    F64x4::from_fn(|l| if a.0[l] > b.0[l] { a.0[l] } else { b.0[l] })
}

/// `d` where it is positive, else +0.0 (a degree or strength the general path skips).
#[inline(always)]
pub fn positive_part(d: F64x4) -> F64x4 {
    max_of(d, F64x4::splat(0.0))
}

/// Triangles `(a, b, c)` with shoulders, one per lane: the parameters of
/// [`MembershipFunction::Triangle`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangleLanes {
    /// Left feet.
    pub a: F64x4,
    /// Peaks.
    pub b: F64x4,
    /// Right feet.
    pub c: F64x4,
    /// Lanes with a left shoulder (degree 1 for `x ≤ b`).
    pub left: M64x4,
    /// Lanes with a right shoulder (degree 1 for `x ≥ b`).
    pub right: M64x4,
}

impl TriangleLanes {
    /// The triangle `mf` in every lane, `None` for another shape.
    pub fn splat(mf: &MembershipFunction) -> Option<Self> {
        let MembershipFunction::Triangle { a, b, c, shoulder } = *mf else {
            return None;
        };
        let side = |s: Shoulder| M64x4([if shoulder == s { u64::MAX } else { 0 }; LANES]);
        Some(Self {
            a: F64x4::splat(a),
            b: F64x4::splat(b),
            c: F64x4::splat(c),
            left: side(Shoulder::Left),
            right: side(Shoulder::Right),
        })
    }

    /// The degrees `μ(x)` lane by lane, with the bits of [`MembershipFunction::degree`] for
    /// every `x` but NaN.
    ///
    /// The general degree is 1 on a shoulder's side, else 0 for `x < a` or `x > c`,
    /// `(x − a)/(b − a)` for `x < b`, 1 at `x = b` and `(c − x)/(c − b)` above. Here each lane
    /// divides the operands of the edge that `x < b` selects — the general path's operands, so
    /// its quotient — and the 1s and 0s are blended over it. Where an edge is vertical (`a = b` or
    /// `b = c`) its quotient divides by zero (no trap, a value that is blended away): `x` then lies
    /// outside `[a, c]` or on `b` whenever that edge is selected. A NaN `x` fails every
    /// comparison but `≠` and keeps the falling edge's quotient, a NaN (whose payload may differ
    /// from the general path's `f64::NAN`; the callers map NaN inputs before).
    #[inline(always)]
    pub fn degree(&self, x: F64x4) -> F64x4 {
        let (a, b, c) = (self.a, self.b, self.c);
        let rising = x.lt(b);
        let edge = F64x4::select(rising, x - a, c - x) / F64x4::select(rising, b - a, c - b);
        let one = F64x4::splat(1.0);
        let inside = F64x4::select(Real::ne(x, b), edge, one);
        let triangle = F64x4::select(F64x4::or(x.lt(a), x.gt(c)), F64x4::splat(0.0), inside);
        let saturated = F64x4::or(
            F64x4::and(self.left, mask(|l| x.0[l] <= b.0[l])),
            F64x4::and(self.right, mask(|l| x.0[l] >= b.0[l])),
        );
        F64x4::select(saturated, one, triangle)
    }
}

/// Most output terms positive at one output point that [`MaxMinOutput`] takes (two for terms
/// that, like the paper's, reach 0 at their neighbours' peaks).
pub const TERMS_PER_POINT: usize = 2;

/// One point of a [`MaxMinOutput`]: `u_p` and the output terms positive there.
#[derive(Debug, Clone, Copy, PartialEq)]
struct OutputPoint {
    /// `u_p` in every lane.
    u: F64x4,
    /// The terms positive at `u_p` (below [`MAX_TERMS`]), padded with term 0.
    terms: [usize; TERMS_PER_POINT],
    /// Their degrees `μ_k(u_p)` in every lane, padded with +0.0.
    mu: [F64x4; TERMS_PER_POINT],
}

/// The output side of a max-min / centroid system, prepared for lanes: the discretized
/// universe and, per point, the output terms with a positive degree there.
#[derive(Debug, Clone, PartialEq)]
pub struct MaxMinOutput {
    points: Vec<OutputPoint>,
}

impl MaxMinOutput {
    /// The output side for the `universe` and the degrees `mu(k, p)` = `μ_k(u_p)` of `terms` (at
    /// most [`MAX_TERMS`]) output terms, or `None` when a degree is −0.0 or NaN (what
    /// [`centroid`](Self::centroid) relies on; the degrees of membership functions on a universe
    /// never are) or more than [`TERMS_PER_POINT`] terms are positive at a point.
    pub fn new(universe: &[f64], terms: usize, mu: impl Fn(usize, usize) -> f64) -> Option<Self> {
        if terms > MAX_TERMS {
            return None;
        }
        let mut points = Vec::with_capacity(universe.len());
        for (p, &u) in universe.iter().enumerate() {
            let degrees: Vec<(usize, f64)> = (0..terms).map(|k| (k, mu(k, p))).collect();
            if degrees.iter().any(|&(_, m)| m.is_nan() || m.is_sign_negative()) {
                return None;
            }
            let positive: Vec<(usize, f64)> = degrees.into_iter().filter(|&(_, m)| m > 0.0).collect();
            if positive.len() > TERMS_PER_POINT {
                return None;
            }
            let entry = |e: usize| positive.get(e).copied().unwrap_or((0, 0.0));
            points.push(OutputPoint {
                u: F64x4::splat(u),
                terms: std::array::from_fn(|e| entry(e).0),
                mu: std::array::from_fn(|e| F64x4::splat(entry(e).1)),
            });
        }
        Some(Self { points })
    }

    /// The centroid `Σ_p u_p μ(u_p) / Σ_p μ(u_p)` of the max-min aggregate
    /// `μ(u_p) = max_k min(w[k], μ_k(u_p))` of output terms fired with strengths `w[k]`, lane by
    /// lane, 0.0 where the aggregate is empty.
    ///
    /// Each lane has the bits of [`centroid`](crate::fuzzy::defuzz::centroid) applied to the
    /// general path's aggregate, provided every strength is +0.0 or positive, never −0.0 or NaN
    /// (pass them through [`positive_part`]); the degrees are, checked in [`new`](Self::new):
    ///
    /// * on such values min and max return one of their operands, and which one does not depend
    ///   on the order, so the maximum may run over the terms in any order and start from +0.0; a
    ///   term with `w[k] = +0.0` (unfired) contributes `min(+0.0, μ) = +0.0`, and a term with
    ///   `μ_k(u_p) = +0.0` contributes +0.0, which change no maximum of values ≥ +0.0 — so only
    ///   the terms positive at `u_p` are visited, and a point where no fired term is positive
    ///   gets +0.0, the general path's untouched entry;
    /// * the sums are the centroid's own, in its order: mirrored pairs `(i, n−1−i)`, then the
    ///   middle point.
    #[inline(always)]
    pub fn centroid(&self, w: &[F64x4; MAX_TERMS]) -> F64x4 {
        let aggregate = |p: &OutputPoint| {
            // `k < MAX_TERMS` by construction; the mask spares the bounds check.
            let mut agg = F64x4::splat(0.0);
            for (&k, &mu) in p.terms.iter().zip(&p.mu) {
                agg = max_of(agg, min_of(w[k % MAX_TERMS], mu));
            }
            agg
        };
        let n = self.points.len();
        let (low, high) = self.points.split_at(n / 2);
        let zero = F64x4::splat(0.0);
        let (mut num, mut den) = (zero, zero);
        for (pi, pj) in low.iter().zip(high.iter().rev()) {
            let (mi, mj) = (aggregate(pi), aggregate(pj));
            num = num + (pi.u * mi + pj.u * mj);
            den = den + (mi + mj);
        }
        if n % 2 == 1 {
            let middle = &high[0];
            let m = aggregate(middle);
            num = num + middle.u * m;
            den = den + m;
        }
        F64x4::select(den.gt(zero), num / den, zero)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuzzy::defuzz::centroid;
    use proptest::prelude::*;

    /// Inputs around a triangle's breakpoints, and anywhere.
    fn near(points: [f64; 3]) -> impl Strategy<Value = f64> {
        let at = prop::sample::select(points.to_vec());
        prop_oneof![
            at.clone(),
            (at.clone(), 1u64..4).prop_map(|(p, k)| f64::from_bits(p.to_bits().wrapping_add(k))),
            (at, 1u64..4).prop_map(|(p, k)| f64::from_bits(p.to_bits().wrapping_sub(k))),
            -3.0..3.0f64,
            prop::sample::select(vec![
                0.0,
                -0.0,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::MAX,
                f64::MIN,
                f64::NAN
            ]),
        ]
    }

    fn triangles() -> impl Strategy<Value = (f64, f64, f64, Shoulder)> {
        let shoulder = prop::sample::select(vec![Shoulder::None, Shoulder::Left, Shoulder::Right]);
        let edges = prop_oneof![Just(0.0), 0.01..2.0f64];
        (-1.5..1.5f64, edges.clone(), edges, shoulder)
            .prop_filter("a < c", |(_, l, r, _)| l + r > 0.0)
            .prop_map(|(b, l, r, s)| (b - l, b, b + r, s))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4000))]

        /// Every lane of the blended degree is the general degree, bit for bit, at and beside
        /// the breakpoints, at ±0, ±∞ and at vertical edges.
        #[test]
        fn triangle_lanes_give_the_general_degree(
            t in prop::array::uniform4(triangles()),
            picks in prop::array::uniform4((0usize..3, any::<prop::sample::Index>())),
        ) {
            let mfs = t.map(|(a, b, c, s)| MembershipFunction::triangle_with_shoulder(a, b, c, s).unwrap());
            let lanes = TriangleLanes {
                a: F64x4::from_fn(|l| t[l].0),
                b: F64x4::from_fn(|l| t[l].1),
                c: F64x4::from_fn(|l| t[l].2),
                left: mask(|l| t[l].3 == Shoulder::Left),
                right: mask(|l| t[l].3 == Shoulder::Right),
            };
            // x per lane: a breakpoint of that lane's triangle, a neighbour of one, or any value.
            let xs: [f64; 4] = std::array::from_fn(|l| {
                let (a, b, c, _) = t[l];
                let (kind, index) = picks[l];
                let base = [a, b, c][index.index(3)];
                match kind {
                    0 => base,
                    1 => base.next_up(),
                    _ => base.next_down(),
                }
            });
            let got = lanes.degree(F64x4(xs));
            for l in 0..LANES {
                prop_assert_eq!(got.0[l].to_bits(), mfs[l].degree(xs[l]).to_bits(), "lane {} x {}", l, xs[l]);
            }
        }

        #[test]
        fn triangle_lanes_anywhere(t in triangles(), x in prop::array::uniform4(near([-1.0, 0.0, 1.0]))) {
            let (a, b, c, s) = t;
            let mf = MembershipFunction::triangle_with_shoulder(a, b, c, s).unwrap();
            let lanes = TriangleLanes {
                a: F64x4::splat(a),
                b: F64x4::splat(b),
                c: F64x4::splat(c),
                left: mask(|_| s == Shoulder::Left),
                right: mask(|_| s == Shoulder::Right),
            };
            let got = lanes.degree(F64x4(x));
            for (&d, &x) in got.0.iter().zip(&x) {
                if x.is_nan() {
                    prop_assert!(d.is_nan());
                } else {
                    prop_assert_eq!(d.to_bits(), mf.degree(x).to_bits(), "x {}", x);
                }
            }
        }

        /// The lanes' centroid of the max-min aggregate is the general aggregate's centroid, bit
        /// for bit, with strengths that are 0 (unfired), positive or saturated.
        #[test]
        fn lanes_centroid_is_the_general_one(
            n in 2usize..24,
            terms in 1usize..8,
            seed in prop::collection::vec(0.0..1.0f64, 8 * 24),
            strengths in prop::collection::vec(prop_oneof![Just(0.0), Just(1.0), 0.0..1.0f64], 8 * LANES),
            lo in -3.0..0.0f64,
            width in 0.1..4.0f64,
        ) {
            let universe: Vec<f64> = (0..n).map(|p| lo + width * p as f64 / (n - 1) as f64).collect();
            // Degrees ≥ +0.0, at most two terms positive per point (some none), as the engine's.
            let mu: Vec<[f64; 24]> = (0..terms)
                .map(|k| std::array::from_fn(|p| {
                    let v = seed[k * 24 + p];
                    let positive = k == p % terms || k == (7 * p + 3) % terms;
                    if positive && v > 0.1 { v } else { 0.0 }
                }))
                .collect();
            let w: [F64x4; MAX_TERMS] =
                std::array::from_fn(|k| F64x4::from_fn(|l| if k < terms { strengths[k * LANES + l] } else { 0.0 }));
            let output = MaxMinOutput::new(&universe, terms, |k, p| mu[k][p]).unwrap();
            let got = output.centroid(&w);
            for l in 0..LANES {
                // The general path: fired terms in order, max of the clipped sets.
                let mut agg = vec![0.0f64; n];
                for (k, wk) in w[..terms].iter().enumerate() {
                    let wk = wk.0[l];
                    if wk > 0.0 {
                        for (a, &m) in agg.iter_mut().zip(&mu[k][..n]) {
                            *a = f64::max(*a, wk.min(m));
                        }
                    }
                }
                prop_assert_eq!(got.0[l].to_bits(), centroid(&universe, &agg).to_bits(), "lane {}", l);
            }
        }
    }

    #[test]
    fn max_min_output_takes_two_terms_per_point_and_no_negative_zero() {
        let universe = [-1.0, 0.0, 1.0];
        assert!(
            MaxMinOutput::new(&universe, 3, |k, p| if k == p || k == p + 1 { 0.5 } else { 0.0 }).is_some()
        );
        assert!(MaxMinOutput::new(&universe, 3, |_, _| 0.5).is_none());
        assert!(MaxMinOutput::new(&universe, 1, |_, p| if p == 1 { -0.0 } else { 1.0 }).is_none());
        assert!(MaxMinOutput::new(&universe, 1, |_, _| f64::NAN).is_none());
        assert!(MaxMinOutput::new(&universe, MAX_TERMS + 1, |_, _| 0.0).is_none());
    }
}

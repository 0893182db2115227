//! sin/cos, exp and tanh over [`Real`] lanes: the polynomials of fdlibm (sin, cos, exp) and
//! Cephes (tanh), branch-free across lanes, with the platform's libm as the fallback outside their
//! fast range. The Horner chains use fused multiply-adds (physics v4).
//!
//! Accuracy, measured against glibc's libm in the tests below (units in the last place of the
//! libm result; glibc's own functions are within 1 ulp of the exact values):
//!
//! | function | fast range | max error vs libm |
//! |---|---|---|
//! | [`sin_cos`] | \|x\| < 10⁶ (beyond: libm) | 1 ulp |
//! | [`exp`] | \|x\| < 708 (beyond, NaN: libm) | 1 ulp |
//! | [`tanh`] | every x (±1 for \|x\| ≥ 20, where tanh rounds to ±1) | 2 ulp |
//!
//! Each lane of an [`F64x4`](super::F64x4) call returns exactly the `f64` call's result for that
//! lane (tested): the fallback is chosen per lane by the lane's own argument.

// The coefficients are fdlibm's and Cephes' published decimal literals, kept digit for digit so
// they can be checked against the sources (they round to the same doubles).
#![allow(clippy::excessive_precision, clippy::approx_constant)]

use super::Real;

/// 1.5·2⁵²: adding and subtracting it rounds a double of magnitude below 2⁵¹ to the nearest
/// integer (ties to even), and the low bits of the sum are that integer (two's complement).
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

/// Above this |x|, [`sin_cos`] falls back to libm: the Cody–Waite reduction below multiplies the
/// quadrant count k by 33-bit pieces of π/2, exact for |k| < 2²⁰ (|x| < 1.6·10⁶).
pub const SIN_COS_FAST_LIMIT: f64 = 1e6;

/// Below this |x| (and above its negative), [`exp`] runs its polynomial; outside (overflow,
/// subnormal results, NaN) it falls back to libm.
pub const EXP_FAST_LIMIT: f64 = 708.0;

// fdlibm's π/2 in three pieces (e_rem_pio2.c): 2/π, the first 33 bits of π/2, the next 33 bits,
// and the tail after those.
const INV_PIO2: f64 = 6.366_197_723_675_813_824_33e-1;
const PIO2_1: f64 = 1.570_796_326_734_125_614_17;
const PIO2_2: f64 = 6.077_100_506_303_965_976_60e-11;
const PIO2_2T: f64 = 2.022_266_248_795_950_631_54e-21;

// fdlibm's minimax coefficients of sin and cos on [−π/4, π/4] (k_sin.c, k_cos.c).
const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// (sin x, cos x).
///
/// Reduction (fdlibm's medium case, both rounds always): k = round(x·2/π),
/// r + y = x − k·π/2 as a double-double with π/2 in 33 + 33 + 53 bits; then the kernels
///
/// ```text
/// sin(r + y) ≈ r − ((z·(y/2 − v·P) − y) − v·S1),   z = r², v = z·r, P = S2 + z(S3 + … + z·S6)
/// cos(r + y) ≈ w + (((1 − w) − z/2) + (z·Q − r·y)),  w = 1 − z/2, Q = z(C1 + z(C2 + … + z·C6))
/// ```
///
/// and the quadrant k mod 4 swaps and negates them.
#[inline(always)]
pub fn sin_cos<L: Real>(x: L) -> (L, L) {
    if L::any(x.abs().gt(L::splat(SIN_COS_FAST_LIMIT))) {
        return x.map2(sin_cos_f64);
    }
    sin_cos_reduced(x)
}

/// One lane of [`sin_cos`] (libm beyond [`SIN_COS_FAST_LIMIT`]).
#[inline]
pub fn sin_cos_f64(x: f64) -> (f64, f64) {
    if x.abs() > SIN_COS_FAST_LIMIT {
        x.sin_cos()
    } else {
        sin_cos_reduced(x)
    }
}

/// sin x.
#[inline(always)]
pub fn sin<L: Real>(x: L) -> L {
    sin_cos(x).0
}

/// cos x.
#[inline(always)]
pub fn cos<L: Real>(x: L) -> L {
    sin_cos(x).1
}

#[inline(always)]
fn sin_cos_reduced<L: Real>(x: L) -> (L, L) {
    let shifted = x * L::splat(INV_PIO2) + L::splat(ROUND_MAGIC);
    let quadrant = shifted.to_bits();
    let k = shifted - L::splat(ROUND_MAGIC);
    // x − k·PIO2_1 is exact (Sterbenz; k·PIO2_1 has at most 53 significant bits).
    let t = x - k * L::splat(PIO2_1);
    let w = k * L::splat(PIO2_2);
    let r0 = t - w;
    let w = k * L::splat(PIO2_2T) - ((t - r0) - w);
    let r = r0 - w;
    let y = (r0 - r) - w;

    let z = r * r;
    let v = z * r;
    let p = z.mul_add(
        z.mul_add(z.mul_add(z.mul_add(L::splat(S6), L::splat(S5)), L::splat(S4)), L::splat(S3)),
        L::splat(S2),
    );
    let s = r - ((z * (L::splat(0.5) * y - v * p) - y) - v * L::splat(S1));
    let q = z * z.mul_add(
        z.mul_add(
            z.mul_add(z.mul_add(z.mul_add(L::splat(C6), L::splat(C5)), L::splat(C4)), L::splat(C3)),
            L::splat(C2),
        ),
        L::splat(C1),
    );
    let hz = L::splat(0.5) * z;
    let wc = L::splat(1.0) - hz;
    let c = wc + (((L::splat(1.0) - wc) - hz) + (z * q - r * y));

    // Quadrant k mod 4: 1 and 3 swap sin and cos; sin is negated in 2, 3 and cos in 1, 2.
    let one = L::splat_bits(1);
    let two = L::splat_bits(2);
    let swap = L::bits_nonzero(quadrant & one);
    let sin_sign = (quadrant & two) << 62;
    let cos_sign = ((quadrant + one) & two) << 62;
    let sin = L::from_bits(L::select(swap, c, s).to_bits() ^ sin_sign);
    let cos = L::from_bits(L::select(swap, s, c).to_bits() ^ cos_sign);
    (sin, cos)
}

// fdlibm's e_exp.c: ln 2 in two pieces (the first has 32 significant bits), 1/ln 2, and the
// coefficients of the rational approximation R(r²) of r·(e^r + 1)/(e^r − 1).
const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
const INV_LN2: f64 = 1.442_695_040_888_963_387_00;
const P1: f64 = 1.666_666_666_666_660_190_37e-1;
const P2: f64 = -2.777_777_777_701_559_338_42e-3;
const P3: f64 = 6.613_756_321_437_934_361_17e-5;
const P4: f64 = -1.653_390_220_546_525_153_90e-6;
const P5: f64 = 4.138_136_797_057_238_460_39e-8;
/// 2⁵² + 1023: adding it to an integer-valued k puts the biased exponent k + 1023 in the low bits.
const EXPONENT_MAGIC: f64 = 4_503_599_627_371_519.0;

/// e^x.
///
/// k = round(x/ln 2), r = (x − k·ln2_hi) − k·ln2_lo, c = r − r²·(P1 + r²(P2 + … + r²·P5)),
/// e^r = 1 − ((k·ln2_lo − r·c/(2 − c)) − (x − k·ln2_hi)), e^x = e^r·2^k (fdlibm).
#[inline(always)]
pub fn exp<L: Real>(x: L) -> L {
    if !L::all(x.abs().lt(L::splat(EXP_FAST_LIMIT))) {
        return x.map(exp_f64);
    }
    exp_reduced(x)
}

/// One lane of [`exp`] (libm outside ±[`EXP_FAST_LIMIT`] and for NaN).
#[inline]
pub fn exp_f64(x: f64) -> f64 {
    if x.abs() < EXP_FAST_LIMIT {
        exp_reduced(x)
    } else {
        x.exp()
    }
}

#[inline(always)]
fn exp_reduced<L: Real>(x: L) -> L {
    let k = ln2_multiple(x);
    let hi = x - k * L::splat(LN2_HI);
    let lo = k * L::splat(LN2_LO);
    let r = hi - lo;
    let t = r * r;
    let c = r - t * exp_series(t);
    let y = L::splat(1.0) - ((lo - (r * c) / (L::splat(2.0) - c)) - hi);
    // |k| ≤ 1022 here.
    y * pow2(k)
}

/// k = round(x/ln 2), integer-valued (ties to even; |x| below 2⁵⁰).
#[inline(always)]
fn ln2_multiple<L: Real>(x: L) -> L {
    (x * L::splat(INV_LN2) + L::splat(ROUND_MAGIC)) - L::splat(ROUND_MAGIC)
}

/// fdlibm's P1 + t(P2 + … + t·P5), the series of r·(e^r + 1)/(e^r − 1) in t = r².
#[inline(always)]
fn exp_series<L: Real>(t: L) -> L {
    t.mul_add(
        t.mul_add(t.mul_add(t.mul_add(L::splat(P5), L::splat(P4)), L::splat(P3)), L::splat(P2)),
        L::splat(P1),
    )
}

/// 2^k for an integer-valued k with |k| ≤ 1022, from its bit pattern (k + 1023 is then a normal
/// biased exponent).
#[inline(always)]
fn pow2<L: Real>(k: L) -> L {
    L::from_bits((k + L::splat(EXPONENT_MAGIC)).to_bits() << 52)
}

/// 2/(e^x + 1) as a fraction (numerator, denominator), for 0 ≤ x ≤ 40: with fdlibm's reduction
/// x = k·ln 2 + r and its e^r = 1 + r + r·c/(2 − c) = (2 + 2r − c)/(2 − c) ([`exp`]),
///
/// ```text
/// 2/(e^x + 1) = 2·(2 − c) / (2^k·(2 + 2r − c) + (2 − c))
/// ```
///
/// so that [`tanh`] divides once, where 1 − 2/(e^x + 1) with e^x first divides twice in series.
#[inline(always)]
fn two_over_exp_plus_one<L: Real>(x: L) -> (L, L) {
    let k = ln2_multiple(x);
    let hi = (-k).mul_add(L::splat(LN2_HI), x);
    let r = (-k).mul_add(L::splat(LN2_LO), hi);
    let t = r * r;
    let c = (-t).mul_add(exp_series(t), r);
    let two_minus_c = L::splat(2.0) - c;
    // 0 ≤ k ≤ 58 here.
    let den = (L::splat(2.0) * r + two_minus_c).mul_add(pow2(k), two_minus_c);
    (L::splat(2.0) * two_minus_c, den)
}

// Cephes tanh.c: tanh x = x + x³·P(x²)/Q(x²) for |x| < 0.625 (Q monic).
const TP0: f64 = -9.643_991_794_250_522_386_28e-1;
const TP1: f64 = -9.928_772_310_019_185_865_64e1;
const TP2: f64 = -1.614_687_684_417_084_479_52e3;
const TQ0: f64 = 1.128_116_784_916_329_314_02e2;
const TQ1: f64 = 2.235_488_390_601_004_485_83e3;
const TQ2: f64 = 4.844_063_053_251_254_860_48e3;

/// tanh x: Cephes' rational approximation x + x³·P(x²)/Q(x²) below |x| = 0.625,
/// 1 − 2/(e^{2|x|} + 1) with the sign of x up to |x| = 20, ±1 beyond (where tanh rounds to ±1),
/// NaN for NaN. Lanes of both ranges compute both forms and a selection keeps the one each |x|
/// needs; a group whose lanes are all in one range computes only its form.
#[inline(always)]
pub fn tanh<L: Real>(x: L) -> L {
    let y = x.abs();
    // Every lane saturated (|x| > 20: no NaN, and the selections below would all keep ±1): skip
    // both forms. The friction's tanh(q̇/v_s) saturates above 20·v_s (0.4 rad/s by default), so
    // whole lane groups often do; the result is the same bits as the general path (test).
    if L::all(y.gt(L::splat(20.0))) {
        return L::splat(1.0).copysign(x);
    }
    let s = x * x;
    let p = s.mul_add(s.mul_add(L::splat(TP0), L::splat(TP1)), L::splat(TP2));
    let q = (s + L::splat(TQ0)).mul_add(s, L::splat(TQ1)).mul_add(s, L::splat(TQ2));
    let near = y.lt(L::splat(0.625));
    // Every lane below 0.625 (no NaN): the rational form alone, without the exponential.
    if L::all(near) {
        return (x * s).mul_add(p / q, x).copysign(x);
    }
    // f64::min keeps 20 for a NaN y, so the exponential stays in its fast range.
    let (num, den) = two_over_exp_plus_one(L::splat(2.0) * y.min(L::splat(20.0)));
    // One division for both forms: P/Q in the lanes below 0.625, 2/(e^{2|x|} + 1) in the others.
    let quotient = L::select(near, p, num) / L::select(near, q, den);
    let small = (x * s).mul_add(quotient, x);
    let large = (L::splat(1.0) - quotient).copysign(x);
    let saturated = L::splat(1.0).copysign(x);
    let far = L::select(y.lt(L::splat(20.0)), large, saturated);
    // The sign of x also for ±0 (x + x·s·ratio is +0 at x = −0).
    let value = L::select(near, small, far).copysign(x);
    // NaN in, NaN out (every comparison above is false for NaN).
    L::select(x.ne(x), x, value)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::F64x4;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Distance in units in the last place between two doubles of the same sign class.
    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        let key = |v: f64| {
            let bits = v.to_bits() as i64;
            if bits < 0 {
                i64::MIN - bits
            } else {
                bits
            }
        };
        key(a).abs_diff(key(b))
    }

    fn arguments(seed: u64, n: usize, draw: impl Fn(&mut ChaCha8Rng) -> f64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| draw(&mut rng)).collect()
    }

    /// The worst ulp distance to libm over `xs`, checking on the way that the four-lane call
    /// returns the one-lane results bit for bit (lanes shifted so every x visits every lane).
    fn worst_ulps(
        xs: &[f64],
        ours: impl Fn(f64) -> f64,
        lanes: impl Fn(F64x4) -> F64x4,
        libm: impl Fn(f64) -> f64,
    ) -> u64 {
        let mut worst = 0;
        for (i, &x) in xs.iter().enumerate() {
            let (mine, exact) = (ours(x), libm(x));
            worst = worst.max(ulps(mine, exact));
            let group = F64x4::from_fn(|k| xs[(i + k) % xs.len()]);
            let out = lanes(group);
            for k in 0..4 {
                assert_eq!(out.0[k].to_bits(), ours(group.0[k]).to_bits(), "lane {k} of {group:?}");
            }
        }
        worst
    }

    #[test]
    fn sin_cos_is_within_one_ulp_of_libm() {
        let mut xs = arguments(1, 200_000, |r| match r.random_range(0..4) {
            0 => r.random_range(-1e6..1e6),
            1 => r.random_range(-10.0..10.0),
            2 => r.random_range(-1e-5..1e-5),
            // Next to the multiples of π/2, where the reduction cancels.
            _ => {
                f64::from(r.random_range(-10_000..10_000)) * std::f64::consts::FRAC_PI_2
                    + r.random_range(-1e-9..1e-9)
            }
        });
        xs.extend([0.0, -0.0, 1e-300, std::f64::consts::PI, 1e6, 2e6, -3e9, 1e300]);
        let sin_worst = worst_ulps(&xs, sin, sin::<F64x4>, f64::sin);
        let cos_worst = worst_ulps(&xs, cos, cos::<F64x4>, f64::cos);
        assert!(sin_worst <= 1 && cos_worst <= 1, "sin {sin_worst} ulp, cos {cos_worst} ulp");
        assert_eq!(sin(-0.0f64).to_bits(), (-0.0f64).to_bits());
        for special in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(special);
            assert!(s.is_nan() && c.is_nan(), "{special}");
        }
    }

    #[test]
    fn tanh_of_a_uniform_group_equals_the_mixed_path() {
        // A group whose lanes are all saturated or all below 0.625 takes a shortcut; a group mixing
        // x with 1.0 (the exponential's range) always computes every form. Both must agree.
        let xs = arguments(3, 100_000, |r| match r.random_range(0..3) {
            0 => r.random_range(-0.7..0.7),
            1 => r.random_range(-25.0..25.0),
            _ => r.random_range(-1e3..1e3),
        });
        for x in xs.into_iter().chain([0.0, -0.0, 0.625, -0.625, 20.0, -20.0, f64::INFINITY, f64::NAN]) {
            let uniform = tanh(F64x4::splat(x)).0[0];
            let mixed = tanh(F64x4([x, 1.0, 1.0, 1.0])).0[0];
            assert_eq!(uniform.to_bits(), mixed.to_bits(), "tanh({x:e})");
            assert_eq!(tanh(x).to_bits(), mixed.to_bits(), "one lane, tanh({x:e})");
        }
    }

    #[test]
    fn exp_is_within_one_ulp_of_libm() {
        let mut xs = arguments(2, 200_000, |r| match r.random_range(0..3) {
            0 => r.random_range(-708.0..708.0),
            1 => r.random_range(-2.0..2.0),
            _ => r.random_range(-1e-8..1e-8),
        });
        xs.extend([0.0, -0.0, 707.9, -707.9, 709.7, 710.0, -745.0, -800.0]);
        let worst = worst_ulps(&xs, exp, exp::<F64x4>, f64::exp);
        assert!(worst <= 1, "exp {worst} ulp");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(f64::NAN).is_nan());
        assert_eq!(exp(f64::INFINITY), f64::INFINITY);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
    }

    #[test]
    fn tanh_is_within_two_ulp_of_libm() {
        let mut xs = arguments(3, 200_000, |r| match r.random_range(0..4) {
            0 => r.random_range(-25.0..25.0),
            1 => r.random_range(-1.0..1.0),
            2 => r.random_range(-0.7..0.7),
            _ => r.random_range(-1e-6..1e-6),
        });
        xs.extend([0.0, -0.0, 0.625, -0.625, 19.999, 20.0, 1e300, -1e300, 1e-300]);
        let worst = worst_ulps(&xs, tanh, tanh::<F64x4>, f64::tanh);
        assert!(worst <= 2, "tanh {worst} ulp");
        assert_eq!(tanh(-0.0f64).to_bits(), (-0.0f64).to_bits());
        assert!(tanh(f64::NAN).is_nan());
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
    }
}

//! Lanes: one numeric type for one environment (`f64`) and for [`WIDTH`] environments at once
//! ([`F64x4`]), so that the single environment and the batch run the same math.
//!
//! Every function of the step that is generic over [`Real`] performs, lane by lane, exactly the
//! IEEE-754 operations of its `f64` instantiation: additions, multiplications, divisions,
//! comparisons, selections and bit manipulations, never a fused multiply-add (Rust does not
//! contract `a * b + c`) and never an operation whose result depends on the other lanes. A lane of
//! the batch therefore computes bit for bit what the single environment computes, whatever the
//! instruction set the kernel was dispatched to (SSE2, AVX2 or AVX-512, see
//! [`batch`](crate::batch)), the
//! lane it sits in or the lanes beside it.
//!
//! [`F64x4`] is a plain `[f64; 4]` with element-wise operators. The kernels that take it are
//! compiled once per instruction set by `multiversion` and selected at run time; within each
//! clone LLVM turns the element-wise loops into that instruction set's vector operations. (A SIMD
//! library such as `wide` picks its instruction set with `cfg(target_feature)` when the crate is
//! compiled, so inside a run-time dispatched clone it would still emit SSE2: a wheel built for
//! baseline x86-64 would never use AVX2.)
//!
//! The transcendental functions of the step ([`math`]: sin/cos, exp, tanh) are written over
//! [`Real`] too, with their accuracy measured against the platform's libm in the tests.

use std::ops::{Add, BitAnd, BitOr, BitXor, Div, Mul, Neg, Shl, Sub};

pub mod math;

/// Environments per lane group in the widest case: [`BatchLanes`] holds one value of each.
///
/// The batch's clones for AVX-512 step groups of eight (one register per value: the independent
/// lanes hide the latency of the divisions and polynomial chains, 1.2–1.3× the throughput of four
/// lanes); its AVX2 and SSE4.1 clones step groups of four in [`F64x4`], where eight lanes are two
/// registers per value (3–7 % less CPU time per kernel step on an AVX2 Zen 3). The closed loop's
/// `step_lanes` keeps groups of eight everywhere (faster there). Same bits either way
/// (docs/performance.md).
pub const WIDTH: usize = 8;

/// The lane type of the batch's groups.
pub type BatchLanes = F64x8;

/// A floating-point value per lane: `f64` (one lane) or [`F64x4`].
///
/// The operators and methods are element-wise IEEE-754 double operations.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + std::fmt::Debug
{
    /// A per-lane boolean.
    type Mask: Copy;
    /// The per-lane bit pattern (`u64`).
    type Bits: Copy
        + BitAnd<Output = Self::Bits>
        + BitOr<Output = Self::Bits>
        + BitXor<Output = Self::Bits>
        + Shl<u32, Output = Self::Bits>
        + Add<Output = Self::Bits>;

    /// Number of lanes.
    const LANES: usize;

    /// `v` in every lane.
    fn splat(v: f64) -> Self;
    /// The lanes `f(0), f(1), …, f(LANES − 1)`.
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
    /// The value in lane `j` (`j < LANES`).
    fn lane(self, j: usize) -> f64;
    /// Sets lane `j` (`j < LANES`) to `v`.
    fn set_lane(&mut self, j: usize, v: f64);
    /// `v` in every lane.
    fn splat_bits(v: u64) -> Self::Bits;
    /// |x|.
    fn abs(self) -> Self;
    /// Lane-wise minimum (`f64::min`: a NaN operand gives the other operand).
    fn min(self, other: Self) -> Self;
    /// Lane-wise maximum (`f64::max`).
    fn max(self, other: Self) -> Self;
    /// |self| with the sign bit of `sign`.
    fn copysign(self, sign: Self) -> Self;
    /// `self < other` per lane (false for NaN).
    fn lt(self, other: Self) -> Self::Mask;
    /// `self >= other` per lane (false for NaN).
    fn ge(self, other: Self) -> Self::Mask;
    /// `self > other` per lane (false for NaN).
    fn gt(self, other: Self) -> Self::Mask;
    /// `self != other` per lane (true for NaN).
    fn ne(self, other: Self) -> Self::Mask;
    /// Lanes where both masks are set.
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// Lanes where either mask is set.
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `if mask { a } else { b }` per lane.
    fn select(mask: Self::Mask, a: Self, b: Self) -> Self;
    /// True when any lane of the mask is set.
    fn any(mask: Self::Mask) -> bool;
    /// True when every lane of the mask is set.
    fn all(mask: Self::Mask) -> bool;
    /// The bit pattern per lane.
    fn to_bits(self) -> Self::Bits;
    /// The value of a bit pattern per lane.
    fn from_bits(bits: Self::Bits) -> Self;
    /// `bits != 0` per lane.
    fn bits_nonzero(bits: Self::Bits) -> Self::Mask;
    /// Applies `f` to every lane (the scalar fallback of a vector function).
    fn map(self, f: impl Fn(f64) -> f64) -> Self;
    /// Applies `f` to every lane, two results.
    fn map2(self, f: impl Fn(f64) -> (f64, f64)) -> (Self, Self);
    /// Lane-wise `f(self, other)`.
    fn zip_map(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self;
    /// The largest lane (`f64::max` fold).
    fn reduce_max(self) -> f64;
    /// self·a + b with one rounding (`f64::mul_add` per lane): an FMA instruction where the
    /// instruction set has one, the C library's `fma` otherwise, the same bits either way.
    fn mul_add(self, a: Self, b: Self) -> Self;
}

impl Real for f64 {
    type Mask = bool;
    type Bits = u64;
    const LANES: usize = 1;

    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn lane(self, j: usize) -> f64 {
        debug_assert_eq!(j, 0, "one lane");
        self
    }
    #[inline(always)]
    fn set_lane(&mut self, j: usize, v: f64) {
        debug_assert_eq!(j, 0, "one lane");
        *self = v;
    }
    #[inline(always)]
    fn splat_bits(v: u64) -> u64 {
        v
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        f64::min(self, other)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        f64::copysign(self, sign)
    }
    #[inline(always)]
    fn lt(self, other: Self) -> bool {
        self < other
    }
    #[inline(always)]
    fn ge(self, other: Self) -> bool {
        self >= other
    }
    #[inline(always)]
    fn gt(self, other: Self) -> bool {
        self > other
    }
    #[inline(always)]
    fn ne(self, other: Self) -> bool {
        self != other
    }
    #[inline(always)]
    fn and(a: bool, b: bool) -> bool {
        a & b
    }
    #[inline(always)]
    fn or(a: bool, b: bool) -> bool {
        a | b
    }
    #[inline(always)]
    fn select(mask: bool, a: Self, b: Self) -> Self {
        if mask {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn any(mask: bool) -> bool {
        mask
    }
    #[inline(always)]
    fn all(mask: bool) -> bool {
        mask
    }
    #[inline(always)]
    fn to_bits(self) -> u64 {
        f64::to_bits(self)
    }
    #[inline(always)]
    fn from_bits(bits: u64) -> Self {
        f64::from_bits(bits)
    }
    #[inline(always)]
    fn bits_nonzero(bits: u64) -> bool {
        bits != 0
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        f(self)
    }
    #[inline(always)]
    fn map2(self, f: impl Fn(f64) -> (f64, f64)) -> (Self, Self) {
        f(self)
    }
    #[inline(always)]
    fn zip_map(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        f(self, other)
    }
    #[inline(always)]
    fn reduce_max(self) -> f64 {
        self
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        f64::mul_add(self, a, b)
    }
}

/// `[e(0), e(1), …, e(n − 1)]` for a lane count of 4 or 8, written out: LLVM turns the written-out
/// lanes into vector instructions inside the kernel. (`std::array::from_fn` and `array::map` are
/// not always inlined, and a call in the middle of the kernel would leave the vector code and run
/// in the baseline instruction set of the caller's crate; a counted loop is unrolled too, but
/// measured 12 % slower.)
macro_rules! lanes_of {
    (4, |$i:ident| $e:expr) => {
        [
            {
                let $i = 0;
                $e
            },
            {
                let $i = 1;
                $e
            },
            {
                let $i = 2;
                $e
            },
            {
                let $i = 3;
                $e
            },
        ]
    };
    (8, |$i:ident| $e:expr) => {
        [
            {
                let $i = 0;
                $e
            },
            {
                let $i = 1;
                $e
            },
            {
                let $i = 2;
                $e
            },
            {
                let $i = 3;
                $e
            },
            {
                let $i = 4;
                $e
            },
            {
                let $i = 5;
                $e
            },
            {
                let $i = 6;
                $e
            },
            {
                let $i = 7;
                $e
            },
        ]
    };
}

/// `[f(0), f(1), f(2)]` written out (see [`lanes_of`]).
#[macro_export]
#[doc(hidden)]
macro_rules! each_axis {
    (|$i:ident| $e:expr) => {
        [
            {
                let $i = 0;
                $e
            },
            {
                let $i = 1;
                $e
            },
            {
                let $i = 2;
                $e
            },
        ]
    };
}

macro_rules! lanewise_binary {
    ($ty:ident, $n:tt, $trait:ident, $method:ident, $op:tt) => {
        impl $trait for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $method(self, rhs: $ty) -> $ty {
                $ty(lanes_of!($n, |i| self.0[i] $op rhs.0[i]))
            }
        }
    };
}

/// The lane types of one width: the f64 lanes, their bit patterns and their masks.
macro_rules! lane_types {
    ($f:ident, $u:ident, $m:ident, $n:tt, $align:literal) => {
#[doc = concat!(stringify!($n), " f64 lanes, element-wise (see the module documentation for why a plain array).")]
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align($align))]
pub struct $f(pub [f64; $n]);

#[doc = concat!(stringify!($n), " u64 lanes: the bit patterns of an [`", stringify!($f), "`].")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align($align))]
pub struct $u(pub [u64; $n]);

#[doc = concat!(stringify!($n), " lane masks (all ones = true), the layout of a vector comparison's result.")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align($align))]
pub struct $m(pub [u64; $n]);

impl $m {
    #[inline(always)]
    fn from_bools(f: impl Fn(usize) -> bool) -> Self {
        $m(lanes_of!($n, |i| if f(i) { u64::MAX } else { 0 }))
    }
}

lanewise_binary!($f, $n, Add, add, +);
lanewise_binary!($f, $n, Sub, sub, -);
lanewise_binary!($f, $n, Mul, mul, *);
lanewise_binary!($f, $n, Div, div, /);
lanewise_binary!($u, $n, BitAnd, bitand, &);
lanewise_binary!($u, $n, BitOr, bitor, |);
lanewise_binary!($u, $n, BitXor, bitxor, ^);

impl Add for $u {
    type Output = $u;
    #[inline(always)]
    fn add(self, rhs: $u) -> $u {
        $u(lanes_of!($n, |i| self.0[i].wrapping_add(rhs.0[i])))
    }
}

impl Shl<u32> for $u {
    type Output = $u;
    #[inline(always)]
    fn shl(self, rhs: u32) -> $u {
        $u(lanes_of!($n, |i| self.0[i] << rhs))
    }
}

impl Neg for $f {
    type Output = $f;
    #[inline(always)]
    fn neg(self) -> $f {
        $f(lanes_of!($n, |i| -self.0[i]))
    }
}

impl Real for $f {
    type Mask = $m;
    type Bits = $u;
    const LANES: usize = $n;

    #[inline(always)]
    fn splat(v: f64) -> Self {
        $f([v; $n])
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        $f(lanes_of!($n, |i| f(i)))
    }
    #[inline(always)]
    fn lane(self, j: usize) -> f64 {
        self.0[j]
    }
    #[inline(always)]
    fn set_lane(&mut self, j: usize, v: f64) {
        self.0[j] = v;
    }
    #[inline(always)]
    fn splat_bits(v: u64) -> $u {
        $u([v; $n])
    }
    #[inline(always)]
    fn abs(self) -> Self {
        $f(lanes_of!($n, |i| self.0[i].abs()))
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        $f(lanes_of!($n, |i| f64::min(self.0[i], other.0[i])))
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        $f(lanes_of!($n, |i| f64::max(self.0[i], other.0[i])))
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        $f(lanes_of!($n, |i| f64::copysign(self.0[i], sign.0[i])))
    }
    #[inline(always)]
    fn lt(self, other: Self) -> $m {
        $m::from_bools(|i| self.0[i] < other.0[i])
    }
    #[inline(always)]
    fn ge(self, other: Self) -> $m {
        $m::from_bools(|i| self.0[i] >= other.0[i])
    }
    #[inline(always)]
    fn gt(self, other: Self) -> $m {
        $m::from_bools(|i| self.0[i] > other.0[i])
    }
    #[inline(always)]
    fn ne(self, other: Self) -> $m {
        $m::from_bools(|i| self.0[i] != other.0[i])
    }
    #[inline(always)]
    fn and(a: $m, b: $m) -> $m {
        $m(lanes_of!($n, |i| a.0[i] & b.0[i]))
    }
    #[inline(always)]
    fn or(a: $m, b: $m) -> $m {
        $m(lanes_of!($n, |i| a.0[i] | b.0[i]))
    }
    #[inline(always)]
    fn select(mask: $m, a: Self, b: Self) -> Self {
        // A bitwise blend (what a vector blend does), which keeps NaN payloads and signed zeros.
        $f(lanes_of!($n, |i| f64::from_bits(
            (a.0[i].to_bits() & mask.0[i]) | (b.0[i].to_bits() & !mask.0[i])
        )))
    }
    #[inline(always)]
    fn any(mask: $m) -> bool {
        mask.0.iter().fold(0, |a, &b| a | b) != 0
    }
    #[inline(always)]
    fn all(mask: $m) -> bool {
        mask.0.iter().fold(u64::MAX, |a, &b| a & b) == u64::MAX
    }
    #[inline(always)]
    fn to_bits(self) -> $u {
        $u(lanes_of!($n, |i| self.0[i].to_bits()))
    }
    #[inline(always)]
    fn from_bits(bits: $u) -> Self {
        $f(lanes_of!($n, |i| f64::from_bits(bits.0[i])))
    }
    #[inline(always)]
    fn bits_nonzero(bits: $u) -> $m {
        $m::from_bools(|i| bits.0[i] != 0)
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        $f(lanes_of!($n, |i| f(self.0[i])))
    }
    #[inline(always)]
    fn map2(self, f: impl Fn(f64) -> (f64, f64)) -> (Self, Self) {
        let pairs: [(f64, f64); $n] = lanes_of!($n, |i| f(self.0[i]));
        ($f(lanes_of!($n, |i| pairs[i].0)), $f(lanes_of!($n, |i| pairs[i].1)))
    }
    #[inline(always)]
    fn zip_map(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        $f(lanes_of!($n, |i| f(self.0[i], other.0[i])))
    }
    #[inline(always)]
    fn reduce_max(self) -> f64 {
        self.0.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        $f(lanes_of!($n, |i| self.0[i].mul_add(a.0[i], b.0[i])))
    }
}

    };
}

lane_types!(F64x4, U64x4, M64x4, 4, 32);
lane_types!(F64x8, U64x8, M64x8, 8, 64);

/// A three-vector per lane (generalized coordinates, rates or torques of each lane's
/// environment), as an array: `[x, y, z]`.
pub type V3<L> = [L; 3];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_blends_bits_and_comparisons_follow_ieee() {
        let a = F64x4([1.0, -0.0, f64::NAN, 3.0]);
        let b = F64x4([2.0, 0.0, 1.0, f64::NAN]);
        let m = a.lt(b);
        assert_eq!(m.0, [u64::MAX, 0, 0, 0]);
        let s = F64x4::select(m, a, b);
        assert_eq!(s.0[0], 1.0);
        assert_eq!(s.0[1].to_bits(), 0.0f64.to_bits());
        assert_eq!(s.0[2], 1.0);
        assert!(s.0[3].is_nan());
        assert!(F64x4::any(a.ne(a)));
        assert!(!F64x4::any(F64x4::splat(1.0).gt(F64x4::splat(2.0))));
        assert_eq!(F64x4([1.0, 5.0, -2.0, 4.0]).reduce_max(), 5.0);
    }
}

//! [`ActionRows`]: the normalized actions of a batched step as the caller holds them, read in
//! place by the stepping threads.
//!
//! A vector env receives its actions as one N×3 array, float32 from most policies and float64
//! from others. Reading row i where environment i is stepped, instead of first converting the
//! whole array into a float64 copy, saves the batch a buffer of 24 bytes per environment and one
//! pass over the actions on the calling thread.

use crate::lanes::{Real, V3};
use crate::Vec3;

/// The values of [`ActionRows`], row-major.
#[derive(Clone, Copy, Debug)]
enum Values<'a> {
    F64(&'a [f64]),
    F32(&'a [f32]),
}

/// N×3 normalized actions, row i for environment i, row-major, in float64 or float32 (widened
/// to float64 exactly), optionally clipped to [−1, 1] as they are read.
///
/// A row reads as `v.clamp(-1.0, 1.0)` of the widened values with clipping and as the widened
/// values without: the bits a caller gets by converting and clipping the array itself first.
#[derive(Clone, Copy, Debug)]
pub struct ActionRows<'a> {
    values: Values<'a>,
    clip: bool,
}

impl<'a> ActionRows<'a> {
    /// Float64 actions, read as they are.
    pub fn f64(values: &'a [f64]) -> Self {
        ActionRows { values: Values::F64(values), clip: false }
    }

    /// Float32 actions, widened to float64.
    pub fn f32(values: &'a [f32]) -> Self {
        ActionRows { values: Values::F32(values), clip: false }
    }

    /// The same actions clipped to [−1, 1] as they are read.
    pub fn clipped(self) -> Self {
        ActionRows { clip: true, ..self }
    }

    /// Number of values (3 per environment).
    pub fn len(&self) -> usize {
        match self.values {
            Values::F64(v) => v.len(),
            Values::F32(v) => v.len(),
        }
    }

    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Rows `first..first + n` in lanes, row `first + j` in lane j (the lanes past `n` zero):
    /// the values of [`ActionRows::row`], read and clipped group by group. Panics if a row is
    /// out of range or `n` exceeds the lanes.
    #[inline(always)]
    pub(crate) fn lanes<L: Real>(&self, first: usize, n: usize) -> V3<L> {
        assert!(n <= L::LANES, "at most one row per lane");
        let mut a = [L::splat(0.0); 3];
        match self.values {
            Values::F64(v) => {
                let rows = &v[3 * first..3 * (first + n)];
                for j in 0..n {
                    for i in 0..3 {
                        a[i].set_lane(j, rows[3 * j + i]);
                    }
                }
            }
            Values::F32(v) => {
                let rows = &v[3 * first..3 * (first + n)];
                for j in 0..n {
                    for i in 0..3 {
                        a[i].set_lane(j, f64::from(rows[3 * j + i]));
                    }
                }
            }
        }
        if self.clip {
            // `f64::clamp(-1, 1)`'s bits, NaN kept: the comparisons are false for NaN.
            let (lo, hi) = (L::splat(-1.0), L::splat(1.0));
            for x in a.iter_mut() {
                *x = L::select(x.lt(lo), lo, L::select(x.gt(hi), hi, *x));
            }
        }
        a
    }

    /// Row `i` as float64 (clipped where asked). Panics if the values have no row `i`.
    #[inline(always)]
    pub fn row(&self, i: usize) -> Vec3 {
        let v = match self.values {
            Values::F64(v) => Vec3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]),
            Values::F32(v) => {
                Vec3::new(f64::from(v[3 * i]), f64::from(v[3 * i + 1]), f64::from(v[3 * i + 2]))
            }
        };
        if self.clip {
            v.map(|x| x.clamp(-1.0, 1.0))
        } else {
            v
        }
    }
}

impl<'a> From<&'a [f64]> for ActionRows<'a> {
    fn from(values: &'a [f64]) -> Self {
        ActionRows::f64(values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_widen_and_clip_as_a_converted_clipped_copy_would() {
        let f32s = [0.1f32, -2.0, 1.5, f32::NAN, 0.75, -0.3];
        let widened: Vec<f64> = f32s.iter().map(|&v| f64::from(v)).collect();
        let clipped: Vec<f64> = widened.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
        for (rows, expected) in [
            (ActionRows::f32(&f32s), &widened),
            (ActionRows::f32(&f32s).clipped(), &clipped),
            (ActionRows::f64(&widened), &widened),
            (ActionRows::f64(&widened).clipped(), &clipped),
        ] {
            assert_eq!(rows.len(), 6);
            for i in 0..2 {
                let got = rows.row(i);
                for k in 0..3 {
                    assert_eq!(got[k].to_bits(), expected[3 * i + k].to_bits(), "row {i}, axis {k}");
                }
            }
        }
        assert!(ActionRows::f64(&[]).is_empty());
    }
}

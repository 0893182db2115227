//! The two kernels of a dense layer, y = x·Wᵀ + b on a batch of rows (W is `n_out × n_in`,
//! row-major, as torch stores `nn.Linear.weight`):
//!
//! * [`dense_dot`]: for each row and output, one dot product over the contiguous weight row, with
//!   eight independent f32 accumulators (so that the compiler vectorizes it and the additions do
//!   not wait on each other). Nothing to set up: the fastest for a few rows.
//! * [`dense_gemm`]: the whole batch as one `matrixmultiply::sgemm` call, which packs the operands
//!   into cache-sized panels and uses the widest SIMD the CPU has (detected at run time). The
//!   packing costs a fixed amount per call, repaid from a few dozen rows on.
//!
//! [`Kernel::Auto`] picks by batch size at [`GEMM_MIN_ROWS`], the crossover measured by the
//! criterion bench `policy/benches/mlp.rs` (docs/performance.md). Both compute in f32; they differ
//! only in the order of the additions (relative differences of order 1e-7).

/// Which dense-layer kernel [`crate::Mlp::act_with`] uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Kernel {
    /// [`Kernel::Dot`] below [`GEMM_MIN_ROWS`] rows, [`Kernel::Gemm`] from there on.
    #[default]
    Auto,
    /// Row-by-row dot products.
    Dot,
    /// One sgemm per layer over the batch.
    Gemm,
}

/// Smallest batch for which [`Kernel::Auto`] uses the sgemm kernel (measured; see the module docs).
pub const GEMM_MIN_ROWS: usize = 8;

impl Kernel {
    /// The concrete kernel for a batch of `rows` rows.
    pub fn resolve(self, rows: usize) -> Kernel {
        match self {
            Kernel::Auto if rows >= GEMM_MIN_ROWS => Kernel::Gemm,
            Kernel::Auto => Kernel::Dot,
            k => k,
        }
    }
}

/// Dot product of two equal-length slices with eight f32 accumulators.
#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ta, tb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut tail = 0.0f32;
    for (x, y) in ta.iter().zip(tb) {
        tail += x * y;
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// y = x·Wᵀ + b for `rows` rows: `x` is rows × n_in, `w` n_out × n_in, `b` n_out (or empty: no
/// bias), `y` rows × n_out, all row-major. The caller checks the lengths.
pub(crate) fn dense_dot(x: &[f32], w: &[f32], b: &[f32], n_in: usize, n_out: usize, y: &mut [f32]) {
    for (xr, yr) in x.chunks_exact(n_in).zip(y.chunks_exact_mut(n_out)) {
        for (j, (out, wr)) in yr.iter_mut().zip(w.chunks_exact(n_in)).enumerate() {
            let bias = if b.is_empty() { 0.0 } else { b[j] };
            *out = dot(xr, wr) + bias;
        }
    }
}

/// [`dense_dot`] as one sgemm: y is first filled with the bias rows, then y = 1·x·Wᵀ + 1·y.
pub(crate) fn dense_gemm(x: &[f32], w: &[f32], b: &[f32], n_in: usize, n_out: usize, y: &mut [f32]) {
    let rows = y.len() / n_out;
    assert!(x.len() == rows * n_in && w.len() == n_out * n_in && y.len() == rows * n_out);
    if b.is_empty() {
        y.fill(0.0);
    } else {
        for yr in y.chunks_exact_mut(n_out) {
            yr.copy_from_slice(b);
        }
    }
    // SAFETY: the assert above bounds every access: x is rows × n_in with row stride n_in; Wᵀ is
    // n_in × n_out read from w (n_out × n_in row-major) with row stride 1 and column stride n_in;
    // y is rows × n_out with row stride n_out. The three slices do not overlap (y is borrowed
    // mutably, x and w shared).
    unsafe {
        matrixmultiply::sgemm(
            rows,
            n_in,
            n_out,
            1.0,
            x.as_ptr(),
            n_in as isize,
            1,
            w.as_ptr(),
            1,
            n_in as isize,
            1.0,
            y.as_mut_ptr(),
            n_out as isize,
            1,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(x: &[f32], w: &[f32], b: &[f32], n_in: usize, n_out: usize) -> Vec<f64> {
        let rows = x.len() / n_in;
        let mut y = vec![0.0f64; rows * n_out];
        for r in 0..rows {
            for j in 0..n_out {
                let s: f64 = (0..n_in).map(|i| f64::from(x[r * n_in + i]) * f64::from(w[j * n_in + i])).sum();
                y[r * n_out + j] = s + b.get(j).map_or(0.0, |&v| f64::from(v));
            }
        }
        y
    }

    /// A deterministic pseudo-random fill in [−1, 1).
    fn fill(n: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s as f32 / u32::MAX as f32) * 2.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn both_kernels_match_an_f64_reference() {
        for (rows, n_in, n_out) in [(1, 26, 128), (3, 7, 5), (17, 128, 128), (64, 128, 3), (9, 1, 1)] {
            let x = fill(rows * n_in, 1);
            let w = fill(n_out * n_in, 2);
            for b in [fill(n_out, 3), Vec::new()] {
                let want = reference(&x, &w, &b, n_in, n_out);
                for kernel in [dense_dot, dense_gemm] {
                    let mut y = vec![f32::NAN; rows * n_out];
                    kernel(&x, &w, &b, n_in, n_out, &mut y);
                    for (k, (&got, &exp)) in y.iter().zip(&want).enumerate() {
                        assert!(
                            (f64::from(got) - exp).abs() <= 1e-5,
                            "{rows}x{n_in}x{n_out} [{k}]: {got} vs {exp}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn auto_switches_at_the_measured_crossover() {
        assert_eq!(Kernel::Auto.resolve(GEMM_MIN_ROWS - 1), Kernel::Dot);
        assert_eq!(Kernel::Auto.resolve(GEMM_MIN_ROWS), Kernel::Gemm);
        assert_eq!(Kernel::Dot.resolve(10_000), Kernel::Dot);
        assert_eq!(Kernel::Gemm.resolve(1), Kernel::Gemm);
    }
}

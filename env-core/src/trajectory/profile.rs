//! Smooth-profile helpers shared by the generators: the minimum-jerk profile (smooth steps, cone
//! ramp), quintic polynomial evaluation (waypoint spline) and the real roots of a quadratic (the
//! spline's exact rate and acceleration extrema).

/// Peak of the first derivative of the minimum-jerk profile 10s³ − 15s⁴ + 6s⁵ on [0, 1] (at s = ½).
pub const MIN_JERK_PEAK_RATE: f64 = 1.875;
/// Peak of |second derivative| of the minimum-jerk profile on [0, 1]: 10/√3 (at s = (3 ∓ √3)/6).
pub const MIN_JERK_PEAK_ACCEL: f64 = 5.773_502_691_896_258;

/// Minimum-jerk profile on s ∈ [0, 1] (clamped outside) with its first two derivatives:
///
/// σ(s) = 10s³ − 15s⁴ + 6s⁵,  σ'(s) = 30s²(1 − s)²,  σ''(s) = 60s(1 − s)(1 − 2s);
///
/// σ = 0 for s ≤ 0 and σ = 1 for s ≥ 1, both with zero derivatives.
#[inline]
pub(super) fn min_jerk(s: f64) -> (f64, f64, f64) {
    if s <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if s >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        let s2 = s * s;
        let s3 = s2 * s;
        let v = s3 * (10.0 + s * (-15.0 + 6.0 * s));
        let d = 30.0 * s2 * (1.0 - s) * (1.0 - s);
        let dd = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s);
        (v, d, dd)
    }
}

/// Value, first and second derivative of the quintic q(τ) = Σ_{n=0..5} c_n τⁿ (Horner form):
///
/// q̇(τ) = Σ n c_n τⁿ⁻¹,  q̈(τ) = Σ n(n − 1) c_n τⁿ⁻².
#[inline]
pub(super) fn quintic_eval(c: &[f64; 6], tau: f64) -> (f64, f64, f64) {
    let q = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
    let qd = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])));
    let qdd = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]));
    (q, qd, qdd)
}

/// Real roots of a x² + b x + c: x = (−b ∓ √(b² − 4ac)) / 2a, NaN where absent (negative
/// discriminant, or all coefficients zero); the linear root −c/b when |a| ≤ 1e-14 · max(|a|, |b|, |c|).
pub(super) fn quadratic_roots(a: f64, b: f64, c: f64) -> [f64; 2] {
    let scale = a.abs().max(b.abs()).max(c.abs());
    if scale == 0.0 {
        return [f64::NAN; 2];
    }
    if a.abs() <= 1e-14 * scale {
        return [if b != 0.0 { -c / b } else { f64::NAN }, f64::NAN];
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return [f64::NAN; 2];
    }
    let sq = disc.sqrt();
    [(-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_peaks_match_the_constants() {
        let n = 100_000;
        let (mut peak_d, mut peak_dd) = (0.0_f64, 0.0_f64);
        for j in 0..=n {
            let (_, d, dd) = min_jerk(j as f64 / n as f64);
            peak_d = peak_d.max(d.abs());
            peak_dd = peak_dd.max(dd.abs());
        }
        assert!(peak_d <= MIN_JERK_PEAK_RATE && MIN_JERK_PEAK_RATE - peak_d < 1e-9, "{peak_d}");
        assert!(peak_dd <= MIN_JERK_PEAK_ACCEL && MIN_JERK_PEAK_ACCEL - peak_dd < 1e-6, "{peak_dd}");
        assert_eq!(min_jerk(-0.5), (0.0, 0.0, 0.0));
        assert_eq!(min_jerk(1.5), (1.0, 0.0, 0.0));
        assert_eq!(min_jerk(0.5).0, 0.5);
    }

    #[test]
    fn quintic_eval_matches_the_expanded_polynomial() {
        let c = [0.5, -1.0, 2.0, 0.25, -3.0, 1.5];
        for tau in [-1.0, 0.0, 0.3, 2.0] {
            let (q, qd, qdd) = quintic_eval(&c, tau);
            let pow = |n: i32| f64::powi(tau, n);
            let q_ref: f64 = (0..6).map(|n| c[n] * pow(n as i32)).sum();
            let qd_ref: f64 = (1..6).map(|n| n as f64 * c[n] * pow(n as i32 - 1)).sum();
            let qdd_ref: f64 = (2..6).map(|n| (n * (n - 1)) as f64 * c[n] * pow(n as i32 - 2)).sum();
            assert!(
                (q - q_ref).abs() < 1e-12 && (qd - qd_ref).abs() < 1e-12 && (qdd - qdd_ref).abs() < 1e-12
            );
        }
    }

    #[test]
    fn quadratic_roots_cover_every_case() {
        assert_eq!(quadratic_roots(1.0, -3.0, 2.0), [1.0, 2.0]);
        assert_eq!(quadratic_roots(0.0, 2.0, -1.0)[0], 0.5);
        assert!(quadratic_roots(0.0, 2.0, -1.0)[1].is_nan());
        assert!(quadratic_roots(1.0, 0.0, 1.0).iter().all(|r| r.is_nan()));
        assert!(quadratic_roots(0.0, 0.0, 0.0).iter().all(|r| r.is_nan()));
        assert!(quadratic_roots(0.0, 0.0, 1.0).iter().all(|r| r.is_nan()));
    }
}

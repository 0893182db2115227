//! Mamdani fuzzy inference engine (paper eqs. 41–49), used by the AFLSMC controller in place of
//! the discontinuous switching term, and usable on its own.
//!
//! A two-input, one-output Mamdani system: crisp inputs `(x, y)` (for the controller the
//! normalized sliding surface and its rate, or error and error rate) are fuzzified by the terms
//! of two [`LinguisticVariable`]s, every rule `IF x is X_i AND y is Y_j THEN u is U_out[i][j]`
//! of a [`RuleTable`] fires with strength
//!
//! `w_ij = min(μ_{X_i}(x), μ_{Y_j}(y))`,
//!
//! clips its output set to `w_ij` (Mamdani min-implication), the clipped sets are aggregated on
//! the discretized output universe `u_0 … u_{n−1}`
//!
//! `μ(u_p) = max_ij min(w_ij, μ_{U_out[i][j]}(u_p))` (max-min, eq. 46) or
//! `μ(u_p) = Σ_ij min(w_ij, μ_{U_out[i][j]}(u_p))` (sum-min, eq. 47),
//!
//! and defuzzified, by default with the centroid `u* = Σ_p u_p μ(u_p) / Σ_p μ(u_p)`
//! (eqs. 48/49).
//!
//! Modules, one concern each:
//! * [`membership`]: membership functions (triangle with optional shoulder, trapezoid, Gaussian);
//! * [`variable`]: linguistic variables (named terms over a universe; the paper's seven terms);
//! * [`ladder`]: sparse fuzzification of neighbouring triangles (at most two terms fire);
//! * [`lanes`]: degrees and the max-min centroid of four evaluations at a time, with the bits
//!   of the scalar path (the AFLSMC supervisor's three axes);
//! * [`rules`]: the rule table (the paper's 7 × 7 anti-diagonal default, user tables);
//! * [`defuzz`]: centroid (COG) and bisector-of-area (COA) defuzzification;
//! * [`engine`]: the inference engine and the control-surface helper;
//! * [`lookup`]: a precomputed, bilinearly interpolated surface.
//!
//! Everything is serde-serializable, and deserialization validates (a rule base can be loaded
//! from JSON). Invalid parameters are reported as [`ConfigError`](env_core::error::ConfigError)s
//! naming the field.
//!
//! ```
//! use baselines::fuzzy::{MamdaniEngine, LookupSurface};
//! let engine = MamdaniEngine::paper_default();
//! assert_eq!(engine.infer(0.0, 0.0), 0.0);
//! assert!(engine.infer(-1.0, -1.0) > 0.9); // NB, NB → PB
//! let lut = LookupSurface::build_default(&engine);
//! assert!((lut.eval(0.3, -0.2) - engine.infer(0.3, -0.2)).abs() < 6e-3);
//! ```

pub mod defuzz;
pub mod engine;
pub mod ladder;
pub mod lanes;
pub mod lookup;
pub mod membership;
pub mod rules;
pub mod variable;

pub use defuzz::Defuzzifier;
pub use engine::{control_surface, Aggregation, And, FiredRule, MamdaniEngine};
pub use ladder::TermLadder;
pub use lookup::LookupSurface;
pub use membership::{MembershipFunction, Shoulder};
pub use rules::{NamedRuleTable, RuleTable};
pub use variable::{LinguisticVariable, Term};

/// Most terms per linguistic variable (bounds the engine's stack buffers).
pub const MAX_TERMS: usize = 16;

/// Most points of the discretized output universe (bounds the engine's stack buffer).
pub const MAX_OUTPUT_POINTS: usize = 257;

/// The paper's output quantization: 13 levels −1, −0.83, …, 0.83, 1.
pub const PAPER_OUTPUT_POINTS: usize = 13;

/// Labels of the paper's seven terms, negative big to positive big.
pub const SEVEN_TERM_NAMES: [&str; 7] = ["NB", "NM", "NS", "Z", "PS", "PM", "PB"];

/// Point `k` of `n` (≥ 2) evenly spaced points over `[lo, hi]` (`k` outside `0..n` extends the
/// grid), computed as `mid + half·(2k − (n − 1))/(n − 1)`: a range symmetric about 0 then gives
/// exactly mirrored points, which the engine's exact odd symmetry relies on.
#[inline]
pub(crate) fn even_point(lo: f64, hi: f64, n: usize, k: isize) -> f64 {
    let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
    mid + half * ((2 * k - (n as isize - 1)) as f64 / (n - 1) as f64)
}

/// The `n` (≥ 2) points [`even_point`]`(lo, hi, n, 0 .. n)`.
pub(crate) fn even_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n as isize).map(|k| even_point(lo, hi, n, k)).collect()
}

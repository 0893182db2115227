//! Mamdani inference: fuzzification, rule firing, min-implication, aggregation and
//! defuzzification over a discretized output universe (paper eqs. 41–49).
//!
//! For crisp inputs `(x, y)`:
//!
//! 1. **Fuzzification**: `μ_{X_i}(x)` for every x-term `i`, `μ_{Y_j}(y)` for every y-term `j`.
//! 2. **Rule firing** (AND of the antecedent): `w_ij = min(μ_{X_i}(x), μ_{Y_j}(y))`
//!    ([`And::Min`], the paper's choice) or `μ_{X_i}(x)·μ_{Y_j}(y)` ([`And::Product`]).
//! 3. **Implication** (Mamdani, min): rule `(i, j)` contributes the clipped set
//!    `min(w_ij, μ_{U_k}(u))`, `k = out[i][j]`.
//! 4. **Aggregation** at every output point `u_p` of the discretized universe:
//!    * [`Aggregation::MaxMin`] (eq. 46): `μ(u_p) = max_ij min(w_ij, μ_{U_out[i][j]}(u_p))`;
//!    * [`Aggregation::SumMin`] (eq. 47): `μ(u_p) = Σ_ij min(w_ij, μ_{U_out[i][j]}(u_p))`.
//!      The sum is **not** clipped at 1: overlapping rules that agree add weight, as in eq. 47
//!      and in the paper's eq. 48; the defuzzifiers are ratios, so values above 1 are harmless.
//! 5. **Defuzzification** ([`Defuzzifier`]): centroid `u* = Σ_p u_p μ(u_p) / Σ_p μ(u_p)`
//!    (eqs. 48/49) or the bisector of area.
//!
//! The output universe is `output_points` evenly spaced points over the output variable's
//! `[min, max]`; the default 13 are the paper's levels −1, −0.83, …, 0.83, 1 on `[−1, 1]`.
//! "Exact" inference below means exact on that discretized universe. When no rule fires
//! (all `w_ij = 0`) the result is 0.0; a NaN input gives NaN.
//!
//! **Shape of the paper's surface** ([`MamdaniEngine::paper_default`]): exactly odd,
//! `u(−x, −y) = −u(x, y)` (bit for bit with max-min, to rounding with sum-min), `u(0, 0) = 0`,
//! and non-increasing along the diagonal `x = y = t` for `|t| ≤ 2/3`. In the saturated corners
//! (`t < −2/3`, where every fired rule concludes PB) the output is not constant but wobbles
//! between 11/12 ≈ 0.917 and 17/18 ≈ 0.944: the outer output term is cut by the universe to
//! the points 5/6 (degree ½) and 1 (degree 1), and clipping it at a height `w ∈ [½, 1]` moves
//! its centroid (with the bisector: between 0.875 and 0.902). This is inherent to clipping
//! with the paper's 13-level universe; the largest centroid output is 17/18, not 1. Oddness
//! needs universes symmetric about 0 (as here); the points and terms are then computed so that
//! they mirror exactly.
//!
//! [`MamdaniEngine::infer`] allocates nothing: it works in stack buffers of [`MAX_TERMS`] degrees
//! per input and [`MAX_OUTPUT_POINTS`] output points, and uses the output terms' degrees at the
//! output points precomputed at construction.

use std::fmt;

use env_core::error::ConfigError;
use serde::{Deserialize, Serialize, Serializer};

use super::defuzz::Defuzzifier;
use super::rules::RuleTable;
use super::variable::{LinguisticVariable, LinguisticVariableRepr};
use super::{even_grid, MAX_OUTPUT_POINTS, MAX_TERMS, PAPER_OUTPUT_POINTS};
use kernel::MaxMinCentroid;

/// Output universes up to this size use a smaller stack buffer in [`MamdaniEngine::infer`].
const SMALL_UNIVERSE: usize = 32;

/// Fuzzy AND of the two antecedent degrees (rule firing strength).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum And {
    /// `w = min(μ_x, μ_y)` (the paper's choice).
    #[default]
    Min,
    /// `w = μ_x · μ_y` (algebraic product, gives a smoother surface).
    Product,
}

impl And {
    /// Combines two degrees.
    #[inline]
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            And::Min => a.min(b),
            And::Product => a * b,
        }
    }
}

/// Aggregation of the rules' clipped output sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregation {
    /// `μ(u) = max_r min(w_r, μ_r(u))` (paper eq. 46, its choice).
    #[default]
    MaxMin,
    /// `μ(u) = Σ_r min(w_r, μ_r(u))` (paper eq. 47), not clipped at 1.
    SumMin,
}

/// One rule with a non-zero firing strength, for inspection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FiredRule {
    /// Index of the x-term.
    pub x_term: usize,
    /// Index of the y-term.
    pub y_term: usize,
    /// Index of the output term.
    pub output_term: usize,
    /// Firing strength `w = AND(μ_x, μ_y)`.
    pub strength: f64,
}

/// A two-input, one-output Mamdani fuzzy inference system.
///
/// Build it with [`new`](Self::new) (defaults: AND = min, max-min aggregation, centroid, 13
/// output points) and the `with_*` methods, or [`paper_default`](Self::paper_default), or load it
/// from JSON:
///
/// ```json
/// {"input_x": {"name": "s", "min": -1, "max": 1, "terms": [...]},
///  "input_y": {...}, "output": {...},
///  "rules": [["PB", "PB", ...], ...],
///  "and_op": "min", "aggregation": "max_min", "defuzzifier": "centroid", "output_points": 13}
/// ```
///
/// Rule cells may be output-term labels or indices; the last four fields are optional (defaults
/// above). Deserialization validates everything and names the field (`input_x.terms[2].mf.b`,
/// `rules[3][4]`, `output_points`, …); serialization writes rules by label.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "EngineRepr")]
pub struct MamdaniEngine {
    input_x: LinguisticVariable,
    input_y: LinguisticVariable,
    output: LinguisticVariable,
    rules: RuleTable,
    and_op: And,
    aggregation: Aggregation,
    defuzz: Defuzzifier,
    /// The discretized output universe `u_p`.
    universe: Vec<f64>,
    /// `μ_{U_k}(u_p)` at `k · n_points + p`.
    out_mu: Vec<f64>,
    /// Per output term, the first and last point with a positive degree.
    out_support: Vec<(usize, usize)>,
    /// The max-min / centroid kernel when the configuration is its own, re-derived whenever the
    /// configuration changes ([`MaxMinCentroid::of`]).
    kernel: Option<Box<MaxMinCentroid>>,
}

impl MamdaniEngine {
    /// An engine with AND = min, max-min aggregation, centroid defuzzification and the paper's
    /// 13 output points. Requires at most [`MAX_TERMS`] terms per variable (checked by the
    /// variables), an `input_x.len() × input_y.len()` rule table whose entries are output terms
    /// (errors name `rules` / `rules[i][j]`), and output terms with a positive degree at one of
    /// the output points at least (`output.terms[k]`).
    pub fn new(
        input_x: LinguisticVariable,
        input_y: LinguisticVariable,
        output: LinguisticVariable,
        rules: RuleTable,
    ) -> Result<Self, ConfigError> {
        Self::build(input_x, input_y, output, rules, PAPER_OUTPUT_POINTS)
    }

    fn build(
        input_x: LinguisticVariable,
        input_y: LinguisticVariable,
        output: LinguisticVariable,
        rules: RuleTable,
        output_points: usize,
    ) -> Result<Self, ConfigError> {
        for (field, v) in [("input_x", &input_x), ("input_y", &input_y), ("output", &output)] {
            v.validate().map_err(|e| e.within(field))?;
        }
        rules.check_against(&input_x, &input_y, &output)?;
        let mut engine = MamdaniEngine {
            input_x,
            input_y,
            output,
            rules,
            and_op: And::Min,
            aggregation: Aggregation::MaxMin,
            defuzz: Defuzzifier::Centroid,
            universe: Vec::new(),
            out_mu: Vec::new(),
            out_support: Vec::new(),
            kernel: None,
        };
        engine.discretize(output_points)?;
        Ok(engine)
    }

    /// The paper's system on normalized signals: inputs x, y ∈ [−1, 1] with the seven terms
    /// NB … PB (shoulders outside), output u ∈ [−1, 1] with the seven terms, the
    /// [`RuleTable::paper_default`] table, AND = min, max-min, centroid, 13 output levels.
    pub fn paper_default() -> Self {
        let input = LinguisticVariable::seven_terms(-1.0, 1.0).expect("valid universe");
        let output = LinguisticVariable::seven_terms_output(-1.0, 1.0).expect("valid universe");
        Self::new(
            input.clone().with_name("x"),
            input.with_name("y"),
            output.with_name("u"),
            RuleTable::paper_default(),
        )
        .expect("the paper's engine is valid")
    }

    /// Sets the AND operator.
    pub fn with_and_op(mut self, and_op: And) -> Self {
        self.and_op = and_op;
        self.refresh_kernel();
        self
    }

    /// Sets the aggregation.
    pub fn with_aggregation(mut self, aggregation: Aggregation) -> Self {
        self.aggregation = aggregation;
        self.refresh_kernel();
        self
    }

    /// Sets the defuzzifier.
    pub fn with_defuzzifier(mut self, defuzz: Defuzzifier) -> Self {
        self.defuzz = defuzz;
        self.refresh_kernel();
        self
    }

    /// Re-discretizes the output universe into `n` evenly spaced points, 2 to
    /// [`MAX_OUTPUT_POINTS`] (field `output_points`).
    pub fn with_output_points(mut self, n: usize) -> Result<Self, ConfigError> {
        self.discretize(n)?;
        Ok(self)
    }

    fn discretize(&mut self, n: usize) -> Result<(), ConfigError> {
        if !(2..=MAX_OUTPUT_POINTS).contains(&n) {
            return Err(ConfigError::new("output_points", n, format!("2 to {MAX_OUTPUT_POINTS}")));
        }
        // Symmetric formula: a universe symmetric about 0 gets exactly mirrored points.
        let universe = even_grid(self.output.min(), self.output.max(), n);
        let mut out_mu = Vec::with_capacity(self.output.len() * n);
        let mut out_support = Vec::with_capacity(self.output.len());
        for (k, term) in self.output.terms().iter().enumerate() {
            let start = out_mu.len();
            out_mu.extend(universe.iter().map(|&u| term.mf.degree(u)));
            let mu = &out_mu[start..];
            match (mu.iter().position(|&m| m > 0.0), mu.iter().rposition(|&m| m > 0.0)) {
                (Some(lo), Some(hi)) => out_support.push((lo, hi)),
                _ => {
                    return Err(ConfigError::new(
                        format!("output.terms[{k}]"),
                        format!("{} = {}", term.name, term.mf),
                        format!(
                            "a set with a positive degree at one of the {n} output points in [{}, {}] \
                             (widen it or raise output_points)",
                            self.output.min(),
                            self.output.max()
                        ),
                    ))
                }
            }
        }
        self.universe = universe;
        self.out_mu = out_mu;
        self.out_support = out_support;
        self.refresh_kernel();
        Ok(())
    }

    /// Derives the kernel for the current configuration.
    fn refresh_kernel(&mut self) {
        self.kernel = MaxMinCentroid::of(self).map(Box::new);
    }

    /// Input variable x (rows of the rule table).
    pub fn input_x(&self) -> &LinguisticVariable {
        &self.input_x
    }

    /// Input variable y (columns of the rule table).
    pub fn input_y(&self) -> &LinguisticVariable {
        &self.input_y
    }

    /// Output variable.
    pub fn output(&self) -> &LinguisticVariable {
        &self.output
    }

    /// Rule table.
    pub fn rules(&self) -> &RuleTable {
        &self.rules
    }

    /// AND operator.
    pub fn and_op(&self) -> And {
        self.and_op
    }

    /// Aggregation.
    pub fn aggregation(&self) -> Aggregation {
        self.aggregation
    }

    /// Defuzzifier.
    pub fn defuzzifier(&self) -> Defuzzifier {
        self.defuzz
    }

    /// The discretized output universe `u_p`, ascending.
    pub fn universe(&self) -> &[f64] {
        &self.universe
    }

    /// Number of output points.
    pub fn output_points(&self) -> usize {
        self.universe.len()
    }

    /// Crisp output `u*(x, y)`; no heap allocation. 0.0 when no rule fires, NaN for a NaN input.
    ///
    /// In the paper's configuration — AND = min, max-min, centroid, input terms that are
    /// ladders ([`TermLadder`](super::TermLadder): the paper's seven terms, any evenly spaced
    /// triangles) and at most 32 output points — it runs on a kernel of its own that visits only
    /// the four rules that can fire (`fuzzy::engine::kernel`); otherwise by
    /// [`infer_general`](Self::infer_general). Both give the same bits (tested on random inputs
    /// and configurations).
    #[inline]
    pub fn infer(&self, x: f64, y: f64) -> f64 {
        if x.is_nan() || y.is_nan() {
            return f64::NAN;
        }
        match &self.kernel {
            Some(kernel) => kernel.infer(x, y),
            None => self.infer_dense(x, y),
        }
    }

    /// [`infer`](Self::infer) by the general path, whatever the configuration: every term
    /// fuzzified, every rule visited, the aggregate in a buffer, the defuzzifier over it (the
    /// reference of the kernel).
    pub fn infer_general(&self, x: f64, y: f64) -> f64 {
        if x.is_nan() || y.is_nan() {
            return f64::NAN;
        }
        self.infer_dense(x, y)
    }

    #[inline]
    fn infer_dense(&self, x: f64, y: f64) -> f64 {
        // A small buffer for the usual coarse universes saves zeroing 2 KiB per call.
        if self.universe.len() <= SMALL_UNIVERSE {
            self.infer_in::<SMALL_UNIVERSE>(x, y)
        } else {
            self.infer_in::<MAX_OUTPUT_POINTS>(x, y)
        }
    }

    #[inline]
    fn infer_in<const N: usize>(&self, x: f64, y: f64) -> f64 {
        let n = self.universe.len();
        let mut agg = [0.0; N];
        if !self.aggregate_into(x, y, &mut agg[..n]) {
            return 0.0;
        }
        self.defuzz.apply(&self.universe, &agg[..n])
    }

    /// The aggregated output set `μ(u_p)` at every output point (for inspection and plots).
    pub fn aggregated(&self, x: f64, y: f64) -> Vec<f64> {
        let mut agg = vec![0.0; self.universe.len()];
        if x.is_nan() || y.is_nan() {
            agg.fill(f64::NAN);
        } else {
            self.aggregate_into(x, y, &mut agg);
        }
        agg
    }

    /// The rules with a non-zero firing strength at `(x, y)`, row by row (for inspection).
    pub fn fired_rules(&self, x: f64, y: f64) -> Vec<FiredRule> {
        let (mx, my) = self.fuzzify(x, y);
        let mut fired = Vec::new();
        for (i, j, k) in self.rules.iter() {
            let strength = self.and_op.apply(mx[i], my[j]);
            if strength > 0.0 {
                fired.push(FiredRule { x_term: i, y_term: j, output_term: k, strength });
            }
        }
        fired
    }

    #[inline]
    fn fuzzify(&self, x: f64, y: f64) -> ([f64; MAX_TERMS], [f64; MAX_TERMS]) {
        let mut mx = [0.0; MAX_TERMS];
        let mut my = [0.0; MAX_TERMS];
        self.input_x.fuzzify_into(x, &mut mx);
        self.input_y.fuzzify_into(y, &mut my);
        (mx, my)
    }

    /// Writes the aggregated set into `agg` (zeroed, one slot per output point); returns whether
    /// any rule fired.
    #[inline]
    fn aggregate_into(&self, x: f64, y: f64, agg: &mut [f64]) -> bool {
        let n = self.universe.len();
        let (nx, ny) = (self.input_x.len(), self.input_y.len());
        let (mx, my) = self.fuzzify(x, y);
        let clipped_into = |agg: &mut [f64], k: usize, w: f64, sum: bool| {
            let (lo, hi) = self.out_support[k];
            let mu = &self.out_mu[k * n + lo..=k * n + hi];
            for (a, &m) in agg[lo..=hi].iter_mut().zip(mu) {
                let v = w.min(m);
                *a = if sum { *a + v } else { a.max(v) };
            }
        };
        let mut fired = false;
        match self.aggregation {
            Aggregation::MaxMin => {
                // max_r min(w_r, μ_k(u)) = max_k min(W_k, μ_k(u)) with W_k = max of the w_r of
                // the rules concluding U_k (min is monotone in w): one pass per output term.
                let mut w_term = [0.0f64; MAX_TERMS];
                for (i, &a) in mx[..nx].iter().enumerate() {
                    if a > 0.0 {
                        for (j, &b) in my[..ny].iter().enumerate() {
                            if b > 0.0 {
                                let k = self.rules.get(i, j);
                                w_term[k] = w_term[k].max(self.and_op.apply(a, b));
                            }
                        }
                    }
                }
                for (k, &w) in w_term[..self.output.len()].iter().enumerate() {
                    if w > 0.0 {
                        fired = true;
                        clipped_into(agg, k, w, false);
                    }
                }
            }
            Aggregation::SumMin => {
                for (i, &a) in mx[..nx].iter().enumerate() {
                    if a > 0.0 {
                        for (j, &b) in my[..ny].iter().enumerate() {
                            let w = self.and_op.apply(a, b);
                            if w > 0.0 {
                                fired = true;
                                clipped_into(agg, self.rules.get(i, j), w, true);
                            }
                        }
                    }
                }
            }
        }
        fired
    }
}

/// The control surface on a grid: `out[i · ys.len() + j] = engine.infer(xs[i], ys[j])`
/// (row-major, x along rows — NumPy's `meshgrid(xs, ys, indexing="ij")` layout).
pub fn control_surface(engine: &MamdaniEngine, xs: &[f64], ys: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(xs.len() * ys.len());
    for &x in xs {
        out.extend(ys.iter().map(|&y| engine.infer(x, y)));
    }
    out
}

impl fmt::Display for MamdaniEngine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Mamdani engine: AND = {:?}, aggregation = {:?}, defuzzifier = {:?}, {} output points",
            self.and_op,
            self.aggregation,
            self.defuzz,
            self.universe.len()
        )?;
        write!(f, "{}{}{}", self.input_x, self.input_y, self.output)?;
        writeln!(f, "rules ({}):", self.rules.len())?;
        write!(f, "{}", self.rules.named(&self.input_x, &self.input_y, &self.output))
    }
}

/// A rule-table cell in JSON: an output-term label or index.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
enum RuleCell {
    Index(usize),
    Name(String),
}

fn default_output_points() -> usize {
    PAPER_OUTPUT_POINTS
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct EngineRepr {
    input_x: LinguisticVariableRepr,
    input_y: LinguisticVariableRepr,
    output: LinguisticVariableRepr,
    rules: Vec<Vec<RuleCell>>,
    #[serde(default)]
    and_op: And,
    #[serde(default)]
    aggregation: Aggregation,
    #[serde(default)]
    defuzzifier: Defuzzifier,
    #[serde(default = "default_output_points")]
    output_points: usize,
}

impl TryFrom<EngineRepr> for MamdaniEngine {
    type Error = ConfigError;

    fn try_from(r: EngineRepr) -> Result<Self, ConfigError> {
        let var = |v: LinguisticVariableRepr, field: &str| {
            LinguisticVariable::try_from(v).map_err(|e| e.within(field))
        };
        let input_x = var(r.input_x, "input_x")?;
        let input_y = var(r.input_y, "input_y")?;
        let output = var(r.output, "output")?;
        let mut rows = Vec::with_capacity(r.rules.len());
        for (i, row) in r.rules.iter().enumerate() {
            let mut idx = Vec::with_capacity(row.len());
            for (j, cell) in row.iter().enumerate() {
                idx.push(match cell {
                    RuleCell::Index(k) => *k,
                    RuleCell::Name(name) => output.term_index(name).ok_or_else(|| {
                        ConfigError::new(
                            format!("rules[{i}][{j}]"),
                            format!("{name:?}"),
                            format!(
                                "a term of `{}`: {}",
                                output.name(),
                                output.terms().iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")
                            ),
                        )
                    })?,
                });
            }
            rows.push(idx);
        }
        let rules = RuleTable::new(rows)?;
        Ok(MamdaniEngine::build(input_x, input_y, output, rules, r.output_points)?
            .with_and_op(r.and_op)
            .with_aggregation(r.aggregation)
            .with_defuzzifier(r.defuzzifier))
    }
}

#[derive(Serialize)]
struct EngineSer<'a> {
    input_x: &'a LinguisticVariable,
    input_y: &'a LinguisticVariable,
    output: &'a LinguisticVariable,
    rules: Vec<Vec<&'a str>>,
    and_op: And,
    aggregation: Aggregation,
    defuzzifier: Defuzzifier,
    output_points: usize,
}

impl Serialize for MamdaniEngine {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let names = self.output.terms();
        EngineSer {
            input_x: &self.input_x,
            input_y: &self.input_y,
            output: &self.output,
            rules: self.rules.rows().map(|r| r.iter().map(|&k| names[k].name.as_str()).collect()).collect(),
            and_op: self.and_op,
            aggregation: self.aggregation,
            defuzzifier: self.defuzz,
            output_points: self.universe.len(),
        }
        .serialize(s)
    }
}

mod kernel;
#[cfg(test)]
mod tests;

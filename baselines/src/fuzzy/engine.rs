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
        self
    }

    /// Sets the aggregation.
    pub fn with_aggregation(mut self, aggregation: Aggregation) -> Self {
        self.aggregation = aggregation;
        self
    }

    /// Sets the defuzzifier.
    pub fn with_defuzzifier(mut self, defuzz: Defuzzifier) -> Self {
        self.defuzz = defuzz;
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
        Ok(())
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
    #[inline]
    pub fn infer(&self, x: f64, y: f64) -> f64 {
        if x.is_nan() || y.is_nan() {
            return f64::NAN;
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuzzy::{MembershipFunction, Shoulder, Term, SEVEN_TERM_NAMES};

    const EPS: f64 = 1e-12;

    fn engines() -> Vec<(&'static str, MamdaniEngine)> {
        let base = MamdaniEngine::paper_default();
        vec![
            ("max-min/centroid", base.clone()),
            ("max-min/coa", base.clone().with_defuzzifier(Defuzzifier::CenterOfArea)),
            ("sum-min/centroid", base.clone().with_aggregation(Aggregation::SumMin)),
            (
                "sum-min/coa/product",
                base.with_aggregation(Aggregation::SumMin)
                    .with_defuzzifier(Defuzzifier::CenterOfArea)
                    .with_and_op(And::Product),
            ),
        ]
    }

    fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
        (0..n).map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64).collect()
    }

    #[test]
    fn paper_universe_is_the_13_levels() {
        let e = MamdaniEngine::paper_default();
        let levels = [-1.0, -0.83, -0.66, -0.5, -0.33, -0.16, 0.0, 0.16, 0.33, 0.5, 0.66, 0.83, 1.0];
        assert_eq!(e.output_points(), 13);
        for (u, l) in e.universe().iter().zip(levels) {
            assert!((u - l).abs() < 0.01, "{u} vs {l}");
        }
        assert_eq!(e.universe()[6], 0.0);
        assert_eq!(e.universe()[0], -1.0);
        assert_eq!(e.universe()[12], 1.0);
    }

    /// Hand computation at (x, y) = (0.5, −0.1) on the paper engine.
    ///
    /// Fuzzification (terms 1/3 apart): x = 0.5 is halfway between PS (1/3) and PM (2/3):
    /// μ_PS = μ_PM = 0.5; y = −0.1: μ_Z = 1 − 0.1·3 = 0.7, μ_NS = 0.3.
    /// Rules (out = clamp(9 − i − j)): (PS, NS) → Z, (PS, Z) → NS, (PM, NS) → NS, (PM, Z) → NM,
    /// strengths min: 0.3, 0.5, 0.3, 0.5. Max per output term: W_Z = 0.3, W_NS = 0.5, W_NM = 0.5.
    /// Output terms on the 13 points u_p = (p − 6)/6: NM = {p1: ½, p2: 1, p3: ½},
    /// NS = {p3: ½, p4: 1, p5: ½}, Z = {p5: ½, p6: 1, p7: ½}.
    /// Max-min aggregate: p1..p5 = 0.5, p6 = p7 = 0.3 (p3: max(½, ½); p5: max(½, 0.3)).
    /// Centroid: Σμ = 5·0.5 + 2·0.3 = 3.1; Σuμ = 0.5·(−5 −4 −3 −2 −1)/6 + 0.3·(0 + 1)/6
    /// = −1.25 + 0.05 = −1.2; u* = −1.2/3.1 = −12/31 ≈ −0.3871.
    #[test]
    fn hand_computed_max_min_centroid() {
        let e = MamdaniEngine::paper_default();
        let fired = e.fired_rules(0.5, -0.1);
        let got: Vec<(usize, usize, usize)> =
            fired.iter().map(|r| (r.x_term, r.y_term, r.output_term)).collect();
        assert_eq!(got, vec![(4, 2, 3), (4, 3, 2), (5, 2, 2), (5, 3, 1)]);
        let strengths: Vec<f64> = fired.iter().map(|r| r.strength).collect();
        for (s, want) in strengths.iter().zip([0.3, 0.5, 0.3, 0.5]) {
            assert!((s - want).abs() < EPS, "{strengths:?}");
        }
        let agg = e.aggregated(0.5, -0.1);
        let want = [0.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.3, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0];
        for (a, w) in agg.iter().zip(want) {
            assert!((a - w).abs() < EPS, "{agg:?}");
        }
        assert!((e.infer(0.5, -0.1) - (-12.0 / 31.0)).abs() < EPS);
    }

    /// Same point with sum-min: each rule adds its clipped set.
    /// p1 = p2 = 0.5 (NM); p3 = 0.5 (NM) + 0.5 (NS, w 0.5) + 0.3 (NS, w 0.3) = 1.3;
    /// p4 = 0.5 + 0.3 = 0.8; p5 = 0.5 + 0.3 (NS) + 0.3 (Z) = 1.1; p6 = p7 = 0.3.
    /// Σμ = 4.8; Σuμ = (−2.5 − 2 − 3.9 − 1.6 − 1.1 + 0 + 0.3)/6 = −1.8; u* = −1.8/4.8 = −3/8.
    /// (The aggregate exceeds 1 at p3 and p5: sum-min is not clipped.)
    #[test]
    fn hand_computed_sum_min_centroid() {
        let e = MamdaniEngine::paper_default().with_aggregation(Aggregation::SumMin);
        let agg = e.aggregated(0.5, -0.1);
        let want = [0.0, 0.5, 0.5, 1.3, 0.8, 1.1, 0.3, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0];
        for (a, w) in agg.iter().zip(want) {
            assert!((a - w).abs() < EPS, "{agg:?}");
        }
        assert!((e.infer(0.5, -0.1) - (-0.375)).abs() < EPS);
    }

    /// Product AND at the same point: strengths 0.15 (Z), 0.35 (NS), 0.15 (NS), 0.35 (NM);
    /// max-min aggregate p1..p5 = 0.35, p6 = p7 = 0.15; Σμ = 2.05,
    /// Σuμ = 0.35·(−15/6) + 0.15·(1/6) = −0.85; u* = −0.85/2.05 = −17/41.
    #[test]
    fn hand_computed_product_and() {
        let e = MamdaniEngine::paper_default().with_and_op(And::Product);
        assert!((e.infer(0.5, -0.1) - (-17.0 / 41.0)).abs() < EPS);
    }

    #[test]
    fn a_single_fired_term_defuzzifies_to_its_peak() {
        // x = 0 is Z only, y = −1/3 is NS only: one rule (Z, NS) → PS fires with strength 1.
        for (name, e) in engines() {
            let fired = e.fired_rules(0.0, -1.0 / 3.0);
            assert_eq!(fired.len(), 1, "{name}");
            assert_eq!(SEVEN_TERM_NAMES[fired[0].output_term], "PS");
            assert!((e.infer(0.0, -1.0 / 3.0) - 1.0 / 3.0).abs() < EPS, "{name}");
        }
        // The paper's rules: (PS, NS) → Z gives exactly 0; (NB, NB) → PB gives the centroid of
        // PB cut by the universe, (1·1 + ½·5/6)/(1 + ½) = 17/18.
        let e = MamdaniEngine::paper_default();
        assert_eq!(e.infer(1.0 / 3.0, -1.0 / 3.0), 0.0);
        assert!((e.infer(-1.0, -1.0) - 17.0 / 18.0).abs() < EPS);
        assert!((e.infer(-7.0, -3.0) - 17.0 / 18.0).abs() < EPS); // shoulders saturate
        assert_eq!(e.infer(0.0, 0.0), 0.0);
    }

    #[test]
    fn no_firing_gives_zero_and_nan_gives_nan() {
        // Three plain triangles (no shoulders): nothing fires outside [−2, 2].
        let v = LinguisticVariable::evenly_spaced("x", &["N", "Z", "P"], -1.0, 1.0, false).unwrap();
        let rules = RuleTable::anti_diagonal(3).unwrap();
        let e = MamdaniEngine::new(v.clone(), v.clone(), v, rules).unwrap();
        assert!(e.fired_rules(5.0, 0.0).is_empty());
        assert_eq!(e.infer(5.0, 0.0), 0.0);
        assert!(e.aggregated(5.0, 0.0).iter().all(|&m| m == 0.0));
        let sum = e.clone().with_aggregation(Aggregation::SumMin);
        assert_eq!(sum.infer(0.0, -3.0), 0.0);
        assert!(e.infer(f64::NAN, 0.0).is_nan());
        assert!(e.infer(0.0, f64::NAN).is_nan());
        // Infinite inputs are fine (shoulders saturate).
        let p = MamdaniEngine::paper_default();
        assert_eq!(p.infer(f64::INFINITY, f64::NEG_INFINITY), 0.0);
    }

    #[test]
    fn engine_is_odd_symmetric() {
        let grid = linspace(-1.5, 1.5, 121);
        for (name, e) in engines() {
            for &x in &grid {
                for &y in &grid {
                    let (a, b) = (e.infer(x, y), e.infer(-x, -y));
                    if e.aggregation() == Aggregation::MaxMin {
                        assert_eq!(a, -b, "{name} at ({x}, {y})");
                    } else {
                        assert!((a + b).abs() < EPS, "{name} at ({x}, {y}): {a} {b}");
                    }
                }
            }
            assert_eq!(e.infer(0.0, 0.0), 0.0, "{name}");
        }
    }

    #[test]
    fn default_surface_decreases_along_the_diagonal() {
        for (name, e) in engines() {
            let ts = linspace(-2.0 / 3.0, 2.0 / 3.0, 801);
            let us: Vec<f64> = ts.iter().map(|&t| e.infer(t, t)).collect();
            for (k, w) in us.windows(2).enumerate() {
                assert!(w[1] <= w[0] + EPS, "{name}: rises at t = {}: {} → {}", ts[k], w[0], w[1]);
            }
            assert!(us[0] > 0.9 && us[800] < -0.9, "{name}");
            // Saturated corners: every fired rule concludes PB; the output stays in a band.
            let lo = if e.defuzzifier() == Defuzzifier::Centroid { 11.0 / 12.0 } else { 0.87 };
            for t in linspace(-3.0, -2.0 / 3.0, 301) {
                let u = e.infer(t, t);
                assert!((lo - EPS..=17.0 / 18.0 + EPS).contains(&u), "{name}: u({t}) = {u}");
            }
        }
    }

    #[test]
    fn surface_is_bounded_by_the_outer_peaks() {
        let e = MamdaniEngine::paper_default();
        let xs = linspace(-2.0, 2.0, 81);
        for u in control_surface(&e, &xs, &xs) {
            assert!(u.abs() <= 17.0 / 18.0 + EPS);
        }
    }

    #[test]
    fn control_surface_is_row_major_over_x() {
        let e = MamdaniEngine::paper_default();
        let xs = [-0.5, 0.0, 0.25];
        let ys = [0.1, 0.7];
        let s = control_surface(&e, &xs, &ys);
        assert_eq!(s.len(), 6);
        for (i, &x) in xs.iter().enumerate() {
            for (j, &y) in ys.iter().enumerate() {
                assert_eq!(s[i * ys.len() + j], e.infer(x, y));
            }
        }
    }

    #[test]
    fn finer_output_universe_changes_the_surface_little() {
        let e13 = MamdaniEngine::paper_default();
        let e257 = MamdaniEngine::paper_default().with_output_points(257).unwrap();
        assert_eq!(e257.universe().len(), 257);
        let grid = linspace(-1.0, 1.0, 41);
        let mut worst = 0.0f64;
        for &x in &grid {
            for &y in &grid {
                worst = worst.max((e13.infer(x, y) - e257.infer(x, y)).abs());
                assert_eq!(e257.infer(x, y), -e257.infer(-x, -y));
            }
        }
        assert!(worst < 0.1, "{worst}");
    }

    #[test]
    fn gaussian_and_trapezoid_terms_work() {
        let g = |m: f64| MembershipFunction::gaussian(m, 0.4).unwrap();
        let terms = |v: [MembershipFunction; 3]| {
            ["N", "Z", "P"].iter().zip(v).map(|(n, mf)| Term { name: n.to_string(), mf }).collect()
        };
        let x = LinguisticVariable::new("x", -1.0, 1.0, terms([g(-1.0), g(0.0), g(1.0)])).unwrap();
        let trap = [
            MembershipFunction::trapezoid(-2.0, -1.5, -1.0, 0.0).unwrap(),
            MembershipFunction::triangle(-1.0, 0.0, 1.0).unwrap(),
            MembershipFunction::triangle_with_shoulder(0.0, 1.0, 2.0, Shoulder::Right).unwrap(),
        ];
        let u = LinguisticVariable::new("u", -1.0, 1.0, terms(trap)).unwrap();
        let e = MamdaniEngine::new(x.clone(), x, u, RuleTable::anti_diagonal(3).unwrap()).unwrap();
        // Gaussians fire all nine rules everywhere.
        assert_eq!(e.fired_rules(0.2, -0.4).len(), 9);
        let v = e.infer(0.3, 0.2);
        assert!(v < 0.0 && v > -1.0, "{v}");
    }

    #[test]
    fn validation_errors_name_the_field() {
        let v7 = LinguisticVariable::seven_terms(-1.0, 1.0).unwrap();
        let out7 = LinguisticVariable::seven_terms_output(-1.0, 1.0).unwrap();
        let v3 = LinguisticVariable::evenly_spaced("x", &["N", "Z", "P"], -1.0, 1.0, true).unwrap();
        let err = MamdaniEngine::new(v3.clone(), v7.clone(), out7.clone(), RuleTable::paper_default());
        assert_eq!(err.unwrap_err().field, "rules");
        let err = MamdaniEngine::new(v7.clone(), v7.clone(), v3.clone(), RuleTable::paper_default());
        assert_eq!(err.unwrap_err().field, "rules[0][0]");
        let e = MamdaniEngine::paper_default();
        assert_eq!(e.clone().with_output_points(1).unwrap_err().field, "output_points");
        assert_eq!(e.with_output_points(MAX_OUTPUT_POINTS + 1).unwrap_err().field, "output_points");
        // An output term narrower than the output grid spacing never shows on the universe.
        let narrow = Term { name: "T".into(), mf: MembershipFunction::triangle(0.05, 0.08, 0.1).unwrap() };
        let wide = Term { name: "W".into(), mf: MembershipFunction::triangle(-1.0, 0.0, 1.0).unwrap() };
        let out = LinguisticVariable::new("u", -1.0, 1.0, vec![wide, narrow]).unwrap();
        let rules = RuleTable::new(vec![vec![0, 1, 0], vec![0, 1, 0], vec![0, 1, 0]]).unwrap();
        let err = MamdaniEngine::new(v3.clone(), v3.clone(), out.clone(), rules.clone());
        assert_eq!(err.unwrap_err().field, "output.terms[1]");
        // …but it does on a fine enough one (via JSON, which discretizes once).
        let mut json = serde_json::to_value(MamdaniEngine::paper_default()).unwrap();
        json["output"] = serde_json::to_value(&out).unwrap();
        json["input_x"] = serde_json::to_value(&v3).unwrap();
        json["input_y"] = serde_json::to_value(&v3).unwrap();
        json["rules"] = serde_json::to_value(rules.to_rows()).unwrap();
        json["output_points"] = 201.into();
        let e: MamdaniEngine = serde_json::from_value(json).unwrap();
        assert_eq!(e.output_points(), 201);
    }

    #[test]
    fn json_round_trip_and_validated_loading() {
        let e = MamdaniEngine::paper_default().with_aggregation(Aggregation::SumMin);
        let json = serde_json::to_string_pretty(&e).unwrap();
        assert!(json.contains("\"PB\"") && json.contains("\"sum_min\""), "{json}");
        let back: MamdaniEngine = serde_json::from_str(&json).unwrap();
        assert_eq!(back, e);
        assert_eq!(back.infer(0.3, -0.55), e.infer(0.3, -0.55));

        // Index cells and omitted options (defaults) are accepted.
        let mut v = serde_json::to_value(MamdaniEngine::paper_default()).unwrap();
        v["rules"] = serde_json::to_value(RuleTable::paper_default().to_rows()).unwrap();
        for k in ["and_op", "aggregation", "defuzzifier", "output_points"] {
            v.as_object_mut().unwrap().remove(k);
        }
        let loaded: MamdaniEngine = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(loaded, MamdaniEngine::paper_default());

        // Errors carry the full field path.
        let mut bad = v.clone();
        bad["rules"][0][1] = "XL".into();
        let err = serde_json::from_value::<MamdaniEngine>(bad).unwrap_err().to_string();
        assert!(err.contains("`rules[0][1]`"), "{err}");
        let mut bad = v.clone();
        bad["input_y"]["terms"][2]["mf"]["c"] = (-5.0).into();
        let err = serde_json::from_value::<MamdaniEngine>(bad).unwrap_err().to_string();
        assert!(err.contains("`input_y.terms[2].mf.c`"), "{err}");
        let mut bad = v;
        bad["defuzzifier"] = "mean_of_maxima".into();
        assert!(serde_json::from_value::<MamdaniEngine>(bad).is_err());
    }

    #[test]
    fn display_shows_variables_and_the_rule_grid() {
        let s = MamdaniEngine::paper_default().to_string();
        assert!(s.contains("rules (49):"), "{s}");
        assert!(s.contains("x\\y | NB NM NS  Z PS PM PB"), "{s}");
        assert!(s.contains("NB: left_shoulder"), "{s}");
    }

    /// Counts heap allocations made by the current thread (installed for this crate's unit-test
    /// binary only).
    mod alloc_counter {
        use std::alloc::{GlobalAlloc, Layout, System};
        use std::cell::Cell;

        thread_local! {
            static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
        }

        pub struct Counting;

        // SAFETY: defers to the system allocator; only counts.
        unsafe impl GlobalAlloc for Counting {
            unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
                let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
                System.alloc(layout)
            }

            unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
                System.dealloc(ptr, layout)
            }
        }

        #[global_allocator]
        static GLOBAL: Counting = Counting;

        pub fn count() -> usize {
            ALLOCATIONS.with(|c| c.get())
        }
    }

    #[test]
    fn infer_does_not_allocate() {
        let engines = engines();
        let grid = linspace(-1.2, 1.2, 37);
        let before = alloc_counter::count();
        let mut acc = 0.0;
        for (_, e) in &engines {
            for &x in &grid {
                for &y in &grid {
                    acc += e.infer(x, y);
                }
            }
        }
        assert_eq!(alloc_counter::count(), before, "infer allocated");
        assert!(acc.is_finite());
    }
}

//! Rule base: a table `out[i][j]` giving, for every pair of input terms (x-term `i`, y-term `j`),
//! the index of the output term of the rule
//!
//! `R_ij: IF x is X_i AND y is Y_j THEN u is U_out[i][j]` (paper eq. 45).
//!
//! A complete table has `n_x × n_y` rules (49 for the paper's seven terms per input).

use std::fmt;

use env_core::error::ConfigError;
use serde::{Deserialize, Serialize, Serializer};

use super::variable::LinguisticVariable;
use super::MAX_TERMS;

/// A complete rule table: `n_x` rows (terms of input x) by `n_y` columns (terms of input y) of
/// output-term indices, stored row-major.
///
/// Serialized as a list of rows of indices (`[[6, 6, …], …]`); deserialization validates it.
/// The engine's own serialization writes the rules by output-term name instead.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(try_from = "Vec<Vec<usize>>")]
pub struct RuleTable {
    n_x: usize,
    n_y: usize,
    out: Vec<usize>,
}

impl RuleTable {
    /// The paper's 7 × 7 table on normalized inputs (x = e or s, y = ė or ṡ; terms NB … PB
    /// indexed 0 … 6): the standard anti-diagonal sliding-mode table
    ///
    /// `out[i][j] = clamp(3 − ((i − 3) + (j − 3)), 0, 6)`,
    ///
    /// i.e. the output is the negated sum of the input levels, saturated. It contains both rules
    /// the paper states (eq. 45: *NB, NB → PB* and *PS, NS → Z*), gives *Z, Z → Z*, and is odd:
    /// `out(6 − i, 6 − j) = 6 − out(i, j)`. With e = q − q_d, a negative error and error rate
    /// call for a positive torque.
    ///
    /// | x \ y | NB | NM | NS | Z  | PS | PM | PB |
    /// |-------|----|----|----|----|----|----|----|
    /// | **NB**| PB | PB | PB | PB | PM | PS | Z  |
    /// | **NM**| PB | PB | PB | PM | PS | Z  | NS |
    /// | **NS**| PB | PB | PM | PS | Z  | NS | NM |
    /// | **Z** | PB | PM | PS | Z  | NS | NM | NB |
    /// | **PS**| PM | PS | Z  | NS | NM | NB | NB |
    /// | **PM**| PS | Z  | NS | NM | NB | NB | NB |
    /// | **PB**| Z  | NS | NM | NB | NB | NB | NB |
    pub fn paper_default() -> Self {
        Self::anti_diagonal(7).expect("7 terms are allowed")
    }

    /// The anti-diagonal table of size `n × n` over `n` output terms (`n` odd, 1 to
    /// [`MAX_TERMS`]): `out[i][j] = clamp(c − ((i − c) + (j − c)), 0, n − 1)`, `c = (n − 1)/2`.
    pub fn anti_diagonal(n: usize) -> Result<Self, ConfigError> {
        if !(1..=MAX_TERMS).contains(&n) || n % 2 != 1 {
            return Err(ConfigError::new("n", n, format!("an odd number from 1 to {MAX_TERMS}")));
        }
        let (m, c) = (n as isize, (n as isize - 1) / 2);
        let out = (0..m)
            .flat_map(|i| (0..m).map(move |j| (c - ((i - c) + (j - c))).clamp(0, m - 1) as usize))
            .collect();
        Ok(RuleTable { n_x: n, n_y: n, out })
    }

    /// A table from rows of output-term indices (row `i` = x-term `i`, column `j` = y-term `j`).
    /// Requires 1 to [`MAX_TERMS`] rows of the same length (1 to [`MAX_TERMS`]) and indices below
    /// [`MAX_TERMS`]; the engine further checks them against its variables.
    pub fn new(rows: Vec<Vec<usize>>) -> Result<Self, ConfigError> {
        let (n_x, n_y) = check_shape(&rows)?;
        let mut out = Vec::with_capacity(n_x * n_y);
        for (i, row) in rows.iter().enumerate() {
            for (j, &k) in row.iter().enumerate() {
                if k >= MAX_TERMS {
                    return Err(ConfigError::new(
                        format!("rules[{i}][{j}]"),
                        k,
                        format!("an output-term index < {MAX_TERMS}"),
                    ));
                }
                out.push(k);
            }
        }
        Ok(RuleTable { n_x, n_y, out })
    }

    /// A table from rows of output-term labels (e.g. `[["PB", "PM"], ["PM", "Z"]]`), resolved
    /// against the terms of `output`.
    pub fn from_names<R, S>(rows: &[R], output: &LinguisticVariable) -> Result<Self, ConfigError>
    where
        R: AsRef<[S]>,
        S: AsRef<str>,
    {
        let rows: Vec<&[S]> = rows.iter().map(|r| r.as_ref()).collect();
        check_shape(&rows)?;
        let mut idx = Vec::with_capacity(rows.len());
        for (i, row) in rows.iter().enumerate() {
            let mut r = Vec::with_capacity(row.len());
            for (j, name) in row.iter().enumerate() {
                let name = name.as_ref();
                let k = output.term_index(name).ok_or_else(|| {
                    ConfigError::new(
                        format!("rules[{i}][{j}]"),
                        format!("{name:?}"),
                        format!("a term of `{}`: {}", output.name(), term_list(output)),
                    )
                })?;
                r.push(k);
            }
            idx.push(r);
        }
        Self::new(idx)
    }

    /// Checks the table against the variables it will be used with: `n_x` must equal the number
    /// of terms of `input_x`, `n_y` that of `input_y`, and every entry must name a term of
    /// `output`. Errors name `rules` or `rules[i][j]`.
    pub fn check_against(
        &self,
        input_x: &LinguisticVariable,
        input_y: &LinguisticVariable,
        output: &LinguisticVariable,
    ) -> Result<(), ConfigError> {
        if self.n_x != input_x.len() || self.n_y != input_y.len() {
            return Err(ConfigError::new(
                "rules",
                format!("{}×{} table", self.n_x, self.n_y),
                format!(
                    "{}×{} (terms of `{}` × terms of `{}`)",
                    input_x.len(),
                    input_y.len(),
                    input_x.name(),
                    input_y.name()
                ),
            ));
        }
        for (i, j, k) in self.iter() {
            if k >= output.len() {
                return Err(ConfigError::new(
                    format!("rules[{i}][{j}]"),
                    k,
                    format!("an index of a term of `{}`: 0 to {}", output.name(), output.len() - 1),
                ));
            }
        }
        Ok(())
    }

    /// Number of x-terms (rows).
    pub fn n_x(&self) -> usize {
        self.n_x
    }

    /// Number of y-terms (columns).
    pub fn n_y(&self) -> usize {
        self.n_y
    }

    /// Number of rules, `n_x · n_y`.
    pub fn len(&self) -> usize {
        self.out.len()
    }

    /// Always `false` (a valid table has at least one rule).
    pub fn is_empty(&self) -> bool {
        self.out.is_empty()
    }

    /// Output-term index of rule `(i, j)`; panics when out of range.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> usize {
        assert!(i < self.n_x && j < self.n_y, "rule ({i}, {j}) outside a {}×{} table", self.n_x, self.n_y);
        self.out[i * self.n_y + j]
    }

    /// The rows, each a slice of `n_y` output-term indices.
    pub fn rows(&self) -> impl Iterator<Item = &[usize]> + '_ {
        self.out.chunks(self.n_y)
    }

    /// Every rule as `(i, j, output index)`, row by row.
    pub fn iter(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        self.out.iter().enumerate().map(move |(r, &k)| (r / self.n_y, r % self.n_y, k))
    }

    /// The table as rows of indices (the inverse of [`new`](Self::new)).
    pub fn to_rows(&self) -> Vec<Vec<usize>> {
        self.rows().map(<[usize]>::to_vec).collect()
    }

    /// `true` if the table is odd: `out(n_x−1−i, n_y−1−j) = n_out−1−out(i, j)` for all rules.
    pub fn is_odd_symmetric(&self, n_out: usize) -> bool {
        self.iter()
            .all(|(i, j, k)| k < n_out && self.get(self.n_x - 1 - i, self.n_y - 1 - j) == n_out - 1 - k)
    }

    /// A display adapter printing the grid with the terms' labels.
    pub fn named<'a>(
        &'a self,
        input_x: &'a LinguisticVariable,
        input_y: &'a LinguisticVariable,
        output: &'a LinguisticVariable,
    ) -> NamedRuleTable<'a> {
        NamedRuleTable { rules: self, input_x, input_y, output }
    }

    fn write_grid(
        &self,
        f: &mut fmt::Formatter<'_>,
        corner: &str,
        row_label: &dyn Fn(usize) -> String,
        col_label: &dyn Fn(usize) -> String,
        cell: &dyn Fn(usize) -> String,
    ) -> fmt::Result {
        let rows: Vec<String> = (0..self.n_x).map(row_label).collect();
        let cols: Vec<String> = (0..self.n_y).map(col_label).collect();
        let cells: Vec<String> = self.out.iter().map(|&k| cell(k)).collect();
        let w0 = rows.iter().map(|s| s.chars().count()).chain([corner.chars().count()]).max();
        let w = cols.iter().chain(&cells).map(|s| s.chars().count()).max().unwrap_or(1);
        let w0 = w0.unwrap_or(1);
        write!(f, "{corner:<w0$} |")?;
        for c in &cols {
            write!(f, " {c:>w$}")?;
        }
        writeln!(f)?;
        writeln!(f, "{}-+{}", "-".repeat(w0), "-".repeat((w + 1) * self.n_y))?;
        for (i, r) in rows.iter().enumerate() {
            write!(f, "{r:<w0$} |")?;
            for c in &cells[i * self.n_y..(i + 1) * self.n_y] {
                write!(f, " {c:>w$}")?;
            }
            writeln!(f)?;
        }
        Ok(())
    }
}

fn check_shape<S>(rows: &[impl AsRef<[S]>]) -> Result<(usize, usize), ConfigError> {
    let n_x = rows.len();
    if !(1..=MAX_TERMS).contains(&n_x) {
        return Err(ConfigError::new("rules", format!("{n_x} rows"), format!("1 to {MAX_TERMS} rows")));
    }
    let n_y = rows[0].as_ref().len();
    if !(1..=MAX_TERMS).contains(&n_y) {
        return Err(ConfigError::new(
            "rules[0]",
            format!("{n_y} entries"),
            format!("1 to {MAX_TERMS} entries"),
        ));
    }
    for (i, r) in rows.iter().enumerate() {
        if r.as_ref().len() != n_y {
            return Err(ConfigError::new(
                format!("rules[{i}]"),
                format!("{} entries", r.as_ref().len()),
                format!("{n_y} entries, like rules[0] (a rectangular table)"),
            ));
        }
    }
    Ok((n_x, n_y))
}

fn term_list(v: &LinguisticVariable) -> String {
    v.terms().iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")
}

impl TryFrom<Vec<Vec<usize>>> for RuleTable {
    type Error = ConfigError;

    fn try_from(rows: Vec<Vec<usize>>) -> Result<Self, ConfigError> {
        RuleTable::new(rows)
    }
}

impl Serialize for RuleTable {
    fn serialize<Ser: Serializer>(&self, s: Ser) -> Result<Ser::Ok, Ser::Error> {
        s.collect_seq(self.rows())
    }
}

/// Grid of output-term indices: rows are x-terms, columns y-terms.
impl fmt::Display for RuleTable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write_grid(f, "x\\y", &|i| i.to_string(), &|j| j.to_string(), &|k| k.to_string())
    }
}

/// A [`RuleTable`] printed with term labels (see [`RuleTable::named`]).
#[derive(Debug, Clone, Copy)]
pub struct NamedRuleTable<'a> {
    rules: &'a RuleTable,
    input_x: &'a LinguisticVariable,
    input_y: &'a LinguisticVariable,
    output: &'a LinguisticVariable,
}

impl fmt::Display for NamedRuleTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let label = |v: &LinguisticVariable, k: usize| {
            v.terms().get(k).map_or_else(|| format!("#{k}"), |t| t.name.clone())
        };
        let corner = format!("{}\\{}", self.input_x.name(), self.input_y.name());
        self.rules.write_grid(f, &corner, &|i| label(self.input_x, i), &|j| label(self.input_y, j), &|k| {
            label(self.output, k)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuzzy::SEVEN_TERM_NAMES;

    fn idx(name: &str) -> usize {
        SEVEN_TERM_NAMES.iter().position(|n| *n == name).unwrap()
    }

    #[test]
    fn paper_table_contains_the_papers_rules() {
        let t = RuleTable::paper_default();
        assert_eq!((t.n_x(), t.n_y(), t.len()), (7, 7, 49));
        assert_eq!(t.get(idx("NB"), idx("NB")), idx("PB"));
        assert_eq!(t.get(idx("PS"), idx("NS")), idx("Z"));
        assert_eq!(t.get(idx("Z"), idx("Z")), idx("Z"));
        assert_eq!(t.get(idx("PB"), idx("PB")), idx("NB"));
        assert_eq!(t.get(idx("NB"), idx("PB")), idx("Z"));
        assert_eq!(t.rows().next().unwrap(), &[6, 6, 6, 6, 5, 4, 3]);
    }

    #[test]
    fn paper_table_is_odd_symmetric() {
        let t = RuleTable::paper_default();
        assert!(t.is_odd_symmetric(7));
        for (i, j, k) in t.iter() {
            assert_eq!(t.get(6 - i, 6 - j), 6 - k);
        }
        let mut rows = t.to_rows();
        rows[0][1] = 5;
        assert!(!RuleTable::new(rows).unwrap().is_odd_symmetric(7));
    }

    #[test]
    fn names_and_indices_build_the_same_table() {
        let out = LinguisticVariable::seven_terms_output(-1.0, 1.0).unwrap();
        let t = RuleTable::paper_default();
        let names: Vec<Vec<&str>> =
            t.rows().map(|r| r.iter().map(|&k| SEVEN_TERM_NAMES[k]).collect()).collect();
        assert_eq!(RuleTable::from_names(&names, &out).unwrap(), t);
        assert_eq!(RuleTable::new(t.to_rows()).unwrap(), t);
        let small = RuleTable::from_names(&[["PB", "Z"], ["Z", "NB"]], &out).unwrap();
        assert_eq!(small.to_rows(), vec![vec![6, 3], vec![3, 0]]);
    }

    #[test]
    fn display_prints_a_grid() {
        let t = RuleTable::paper_default();
        let s = t.to_string();
        assert_eq!(s.lines().count(), 9);
        assert!(s.lines().nth(2).unwrap().ends_with("6 6 6 6 5 4 3"), "{s}");
        let v = LinguisticVariable::seven_terms(-1.0, 1.0).unwrap();
        let e = v.clone().with_name("e");
        let de = v.with_name("de");
        let out = LinguisticVariable::seven_terms_output(-1.0, 1.0).unwrap().with_name("u");
        let s = t.named(&e, &de, &out).to_string();
        assert!(s.starts_with("e\\de |"), "{s}");
        assert!(s.contains("\nNB   | PB PB PB PB PM PS  Z\n"), "{s}");
        assert!(s.ends_with("\nPB   |  Z NS NM NB NB NB NB\n"), "{s}");
    }

    #[test]
    fn validation_names_the_field() {
        assert_eq!(RuleTable::new(vec![]).unwrap_err().field, "rules");
        assert_eq!(RuleTable::new(vec![vec![]]).unwrap_err().field, "rules[0]");
        assert_eq!(RuleTable::new(vec![vec![1, 2], vec![1]]).unwrap_err().field, "rules[1]");
        assert_eq!(RuleTable::new(vec![vec![1, 99]]).unwrap_err().field, "rules[0][1]");
        let out = LinguisticVariable::seven_terms_output(-1.0, 1.0).unwrap();
        let err = RuleTable::from_names(&[["PB", "XX"]], &out).unwrap_err();
        assert_eq!(err.field, "rules[0][1]");
        assert!(err.allowed.contains("NB, NM"), "{err}");
        let v3 = LinguisticVariable::evenly_spaced("x", &["N", "Z", "P"], -1.0, 1.0, true).unwrap();
        let err = RuleTable::paper_default().check_against(&v3, &v3, &v3).unwrap_err();
        assert_eq!(err.field, "rules");
        let t = RuleTable::new(vec![vec![0, 1, 2], vec![0, 1, 2], vec![0, 1, 3]]).unwrap();
        assert_eq!(t.check_against(&v3, &v3, &v3).unwrap_err().field, "rules[2][2]");
    }

    #[test]
    fn serde_round_trip() {
        let t = RuleTable::paper_default();
        let json = serde_json::to_string(&t).unwrap();
        assert!(json.starts_with("[[6,6,6,6,5,4,3],"));
        assert_eq!(serde_json::from_str::<RuleTable>(&json).unwrap(), t);
        let err = serde_json::from_str::<RuleTable>("[[1,2],[3]]").unwrap_err();
        assert!(err.to_string().contains("`rules[1]`"), "{err}");
    }
}

//! `MamdaniEngine`: the baselines crate's two-input Mamdani fuzzy inference system.

use baselines::fuzzy::{control_surface, Aggregation, And, Defuzzifier, MamdaniEngine};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use serde::de::DeserializeOwned;

use crate::arrays::{read_f64, Spec};
use crate::errors::{config_error, invalid_argument};

/// A two-input, one-output Mamdani fuzzy system (membership functions, 2-D rule table, AND,
/// aggregation, defuzzification over a discretized output universe).
///
/// Build it with `MamdaniEngine.paper_default()` (the paper's 7 × 7 table, max-min, centroid,
/// 13 output levels) or `MamdaniEngine.from_json(text)`; every invalid part raises `ValueError`
/// naming the field (`input_x.terms[2].mf.b`, `rules[3][4]`, …). Pickles as its JSON.
#[pyclass(name = "MamdaniEngine", module = "spherical_gym._native", frozen)]
#[derive(Clone)]
pub struct PyMamdaniEngine {
    inner: MamdaniEngine,
}

fn parse_option<T: DeserializeOwned>(field: &str, value: &str, allowed: &str) -> PyResult<T> {
    serde_json::from_value(serde_json::Value::String(value.to_string()))
        .map_err(|_| invalid_argument(field, format!("{value:?}"), allowed))
}

fn name_of<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_value(value).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}

fn check_input(name: &str, v: f64) -> PyResult<()> {
    if v.is_nan() {
        Err(invalid_argument(name, v, "a number (not NaN; ±inf allowed)"))
    } else {
        Ok(())
    }
}

impl PyMamdaniEngine {
    fn variable(&self, which: &str) -> PyResult<&baselines::fuzzy::LinguisticVariable> {
        match which {
            "x" | "input_x" => Ok(self.inner.input_x()),
            "y" | "input_y" => Ok(self.inner.input_y()),
            "output" | "u" => Ok(self.inner.output()),
            other => Err(invalid_argument("variable", format!("{other:?}"), "one of: x, y, output")),
        }
    }

    fn read_inputs(obj: &Bound<'_, PyAny>, name: &str, out: &mut Vec<f64>) -> PyResult<Vec<usize>> {
        // NaN is rejected by `read_f64` (finite check); ±inf is too, which the 1-D helpers accept
        // only as scalars (`infer`).
        read_f64(obj, &Spec { name, shape: &[None], labels: &["N"] }, out)
    }
}

#[pymethods]
impl PyMamdaniEngine {
    /// The paper's engine: inputs x, y ∈ [−1, 1] with seven terms NB … PB (shoulders outside),
    /// output u ∈ [−1, 1] with seven terms, the anti-diagonal 7 × 7 rule table, AND = min,
    /// max-min aggregation, centroid over 13 output levels.
    #[staticmethod]
    fn paper_default() -> Self {
        Self { inner: MamdaniEngine::paper_default() }
    }

    /// Parses and validates an engine description (see the baselines crate's `MamdaniEngine`).
    #[staticmethod]
    fn from_json(json: &str) -> PyResult<Self> {
        serde_json::from_str::<MamdaniEngine>(json).map(|inner| Self { inner }).map_err(|e| {
            // serde wraps the validation error's text; report it as a ValueError naming the field.
            invalid_argument("engine", e, "a valid MamdaniEngine JSON description")
        })
    }

    /// The description as JSON (rules by output-term label).
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(|e| invalid_argument("engine", e, "a serializable engine"))
    }

    /// A copy with some inference options changed: `and_op` (`min`, `product`), `aggregation`
    /// (`max_min`, `sum_min`), `defuzzifier` (`centroid`, `center_of_area`), `output_points`
    /// (2 to 257).
    #[pyo3(signature = (and_op = None, aggregation = None, defuzzifier = None, output_points = None))]
    fn with_options(
        &self,
        and_op: Option<&str>,
        aggregation: Option<&str>,
        defuzzifier: Option<&str>,
        output_points: Option<usize>,
    ) -> PyResult<Self> {
        let mut e = self.inner.clone();
        if let Some(v) = and_op {
            e = e.with_and_op(parse_option::<And>("and_op", v, "one of: min, product")?);
        }
        if let Some(v) = aggregation {
            e = e.with_aggregation(parse_option::<Aggregation>(
                "aggregation",
                v,
                "one of: max_min, sum_min",
            )?);
        }
        if let Some(v) = defuzzifier {
            e = e.with_defuzzifier(parse_option::<Defuzzifier>(
                "defuzzifier",
                v,
                "one of: centroid, center_of_area",
            )?);
        }
        if let Some(n) = output_points {
            e = e.with_output_points(n).map_err(config_error)?;
        }
        Ok(Self { inner: e })
    }

    /// Crisp output u*(x, y) (0.0 when no rule fires).
    fn infer(&self, x: f64, y: f64) -> PyResult<f64> {
        check_input("x", x)?;
        check_input("y", y)?;
        Ok(self.inner.infer(x, y))
    }

    /// Crisp outputs for paired 1-D arrays `xs`, `ys` of equal length (float64 (N,)).
    fn infer_many<'py>(
        &self,
        py: Python<'py>,
        xs: &Bound<'py, PyAny>,
        ys: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        Self::read_inputs(xs, "xs", &mut x)?;
        Self::read_inputs(ys, "ys", &mut y)?;
        if x.len() != y.len() {
            return Err(invalid_argument(
                "ys",
                format!("{} elements", y.len()),
                &format!("{} elements (as xs)", x.len()),
            ));
        }
        let engine = &self.inner;
        let out: Vec<f64> = py.detach(|| x.iter().zip(&y).map(|(&a, &b)| engine.infer(a, b)).collect());
        Ok(PyArray1::from_vec(py, out))
    }

    /// The control surface on the grid `xs × ys`: float64 (len(xs), len(ys)), x along rows.
    fn surface<'py>(
        &self,
        py: Python<'py>,
        xs: &Bound<'py, PyAny>,
        ys: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        Self::read_inputs(xs, "xs", &mut x)?;
        Self::read_inputs(ys, "ys", &mut y)?;
        let engine = &self.inner;
        let out = py.detach(|| control_surface(engine, &x, &y));
        PyArray1::from_vec(py, out).reshape([x.len(), y.len()])
    }

    /// The aggregated output set μ(u_p) at every output point, float64 (P,).
    fn aggregated<'py>(&self, py: Python<'py>, x: f64, y: f64) -> PyResult<Bound<'py, PyArray1<f64>>> {
        check_input("x", x)?;
        check_input("y", y)?;
        Ok(PyArray1::from_vec(py, self.inner.aggregated(x, y)))
    }

    /// The rules firing at (x, y): a list of `(x_term, y_term, output_term, strength)`.
    fn fired_rules(&self, x: f64, y: f64) -> PyResult<Vec<(usize, usize, usize, f64)>> {
        check_input("x", x)?;
        check_input("y", y)?;
        Ok(self
            .inner
            .fired_rules(x, y)
            .iter()
            .map(|r| (r.x_term, r.y_term, r.output_term, r.strength))
            .collect())
    }

    /// Degrees of every term of `variable` (`x`, `y` or `output`) at `value`: `[(name, degree)]`.
    fn fuzzify(&self, variable: &str, value: f64) -> PyResult<Vec<(String, f64)>> {
        check_input("value", value)?;
        Ok(self.variable(variable)?.fuzzify(value).into_iter().map(|(n, d)| (n.to_string(), d)).collect())
    }

    /// Term names of `variable` (`x`, `y` or `output`).
    fn term_names(&self, variable: &str) -> PyResult<Vec<String>> {
        Ok(self.variable(variable)?.terms().iter().map(|t| t.name.clone()).collect())
    }

    /// The rule table as output-term indices, (n_x, n_y) rows.
    fn rule_indices(&self) -> Vec<Vec<usize>> {
        self.inner.rules().to_rows()
    }

    /// The discretized output universe u_p, float64 (P,).
    #[getter]
    fn universe<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.universe())
    }

    /// Number of output points P.
    #[getter]
    fn output_points(&self) -> usize {
        self.inner.output_points()
    }

    /// The AND operator: `min` or `product`.
    #[getter]
    fn and_op(&self) -> String {
        name_of(&self.inner.and_op())
    }

    /// The aggregation: `max_min` or `sum_min`.
    #[getter]
    fn aggregation(&self) -> String {
        name_of(&self.inner.aggregation())
    }

    /// The defuzzifier: `centroid` or `center_of_area`.
    #[getter]
    fn defuzzifier(&self) -> String {
        name_of(&self.inner.defuzzifier())
    }

    /// A human-readable description (variables, terms, rule table).
    fn describe(&self) -> String {
        self.inner.to_string()
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let ctor = py.get_type::<PyMamdaniEngine>().getattr("from_json")?;
        Ok((ctor, PyTuple::new(py, [self.to_json()?])?))
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyMamdaniEngine>().is_ok_and(|o| o.get().inner == self.inner)
    }

    fn __repr__(&self) -> String {
        format!(
            "MamdaniEngine({}×{} rules, and_op={}, aggregation={}, defuzzifier={}, output_points={})",
            self.inner.rules().n_x(),
            self.inner.rules().n_y(),
            self.and_op(),
            self.aggregation(),
            self.defuzzifier(),
            self.inner.output_points()
        )
    }
}

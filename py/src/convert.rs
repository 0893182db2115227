//! Rust values as Python objects: metrics and reward-term dicts, sampled parameters as JSON.

use env_core::metrics::EpisodeMetrics;
use env_core::reward::RewardTerms;
use env_core::scenario::SampledScenario;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Episode metrics as a dict in the order of `METRIC_NAMES` (`failed` a bool, `steps` an int,
/// the rest floats).
pub fn metrics_dict<'py>(py: Python<'py>, m: &EpisodeMetrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("rmse_deg", m.rmse_deg)?;
    d.set_item("max_err_deg", m.max_err_deg)?;
    d.set_item("iae", m.iae)?;
    d.set_item("chattering", m.chattering)?;
    d.set_item("hf_power", m.hf_power)?;
    d.set_item("energy_j", m.energy_j)?;
    d.set_item("saturation", m.saturation)?;
    d.set_item("failed", m.failed)?;
    d.set_item("steps", m.steps)?;
    Ok(d)
}

/// The reward-term names as interned Python strings, made once (the per-step dict then neither
/// allocates nor hashes its keys).
static TERM_KEYS: pyo3::sync::GILOnceCell<Vec<Py<pyo3::types::PyString>>> = pyo3::sync::GILOnceCell::new();

/// Reward terms as a dict in the order of `REWARD_TERM_NAMES`.
pub fn terms_dict<'py>(py: Python<'py>, t: &RewardTerms) -> PyResult<Bound<'py, PyDict>> {
    let keys = TERM_KEYS.get_or_init(py, || {
        RewardTerms::NAMES.iter().map(|name| pyo3::types::PyString::intern(py, name).unbind()).collect()
    });
    let d = PyDict::new(py);
    for (key, v) in keys.iter().zip(t.to_array()) {
        d.set_item(key.bind(py), v)?;
    }
    Ok(d)
}

/// The sampled true plant, disturbance and sensor parameters as JSON.
pub fn sampled_json(s: &SampledScenario) -> String {
    serde_json::to_string(s).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// A JSON value as Python's `json.loads` reads it (integers and floats kept apart, objects in
/// document order), for [`stacked_true_params`].
enum Node {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    List(Vec<Node>),
    Map(Vec<(String, Node)>),
    /// An integer beyond i64 (Python would keep it as an int): the fast path declines.
    Other,
}

impl<'de> serde::Deserialize<'de> for Node {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Node;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a JSON value")
            }
            fn visit_unit<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_bool<E>(self, v: bool) -> Result<Node, E> {
                Ok(Node::Bool(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Node, E> {
                Ok(Node::Int(v))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Node, E> {
                Ok(i64::try_from(v).map_or(Node::Other, Node::Int))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Node, E> {
                Ok(Node::Float(v))
            }
            fn visit_str<E>(self, v: &str) -> Result<Node, E> {
                Ok(Node::Str(v.to_owned()))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Node, A::Error> {
                let mut items = Vec::new();
                while let Some(item) = seq.next_element()? {
                    items.push(item);
                }
                Ok(Node::List(items))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
                let mut entries: Vec<(String, Node)> = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, Node>()? {
                    // json.loads keeps the last of duplicate keys, at the first one's place.
                    match entries.iter_mut().find(|(key, _)| *key == k) {
                        Some(slot) => slot.1 = v,
                        None => entries.push((k, v)),
                    }
                }
                Ok(Node::Map(entries))
            }
        }
        deserializer.deserialize_any(V)
    }
}

/// A bool mask of `n` with `rows` set.
fn row_mask<'py>(py: Python<'py>, n: usize, rows: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    scatter(py, n, rows, rows.iter().map(|_| true))
}

/// A zero (N,) array with `values` at `rows` (written in place: no full-length copy).
fn scatter<'py, T: numpy::Element + Copy>(
    py: Python<'py>,
    n: usize,
    rows: &[usize],
    values: impl Iterator<Item = T>,
) -> PyResult<Bound<'py, PyAny>> {
    use numpy::{PyArray1, PyArrayMethods};
    let array = PyArray1::<T>::zeros(py, n, false);
    {
        let mut rw = array.readwrite();
        let slice = rw.as_slice_mut()?;
        for (&r, v) in rows.iter().zip(values) {
            slice[r] = v;
        }
    }
    Ok(array.into_any())
}

/// One column: the values of one key across the environments, stacked as Gymnasium's
/// `VectorEnv._add_info` stacks them (dtype from the first value; lists as float64 rows, as
/// `parse_true_params` makes them float64 arrays). `None` where the values are irregular.
fn stack_column<'py>(
    py: Python<'py>,
    n: usize,
    rows: &[usize],
    vals: &[&Node],
) -> PyResult<Option<Bound<'py, PyAny>>> {
    use numpy::PyArrayMethods;
    let out = match vals[0] {
        Node::Map(_) => {
            let maps: Option<Vec<&[(String, Node)]>> =
                vals.iter().map(|v| if let Node::Map(m) = v { Some(m.as_slice()) } else { None }).collect();
            return Ok(match maps {
                Some(maps) => stack_maps(py, n, rows, &maps)?.map(Bound::into_any),
                None => None,
            });
        }
        Node::Float(_) => {
            let Some(xs) =
                vals.iter().map(|v| if let Node::Float(x) = v { Some(*x) } else { None }).collect()
            else {
                return Ok(None);
            };
            let xs: Vec<f64> = xs;
            scatter(py, n, rows, xs.into_iter())?
        }
        Node::Int(_) => {
            let Some(xs) = vals.iter().map(|v| if let Node::Int(x) = v { Some(*x) } else { None }).collect()
            else {
                return Ok(None);
            };
            let xs: Vec<i64> = xs;
            scatter(py, n, rows, xs.into_iter())?
        }
        Node::Bool(_) => {
            let Some(xs) = vals.iter().map(|v| if let Node::Bool(x) = v { Some(*x) } else { None }).collect()
            else {
                return Ok(None);
            };
            let xs: Vec<bool> = xs;
            scatter(py, n, rows, xs.into_iter())?
        }
        Node::List(first) => {
            let width = first.len();
            let mut flat = Vec::with_capacity(rows.len() * width);
            for v in vals {
                let Node::List(items) = v else { return Ok(None) };
                if items.len() != width {
                    return Ok(None);
                }
                for item in items {
                    flat.push(match item {
                        Node::Float(x) => *x,
                        Node::Int(x) => *x as f64,
                        _ => return Ok(None),
                    });
                }
            }
            let array = numpy::PyArray2::<f64>::zeros(py, [n, width], false);
            {
                let mut rw = array.readwrite();
                let slice = rw.as_slice_mut()?;
                for (&r, chunk) in rows.iter().zip(flat.chunks_exact(width.max(1))) {
                    slice[r * width..(r + 1) * width].copy_from_slice(&chunk[..width]);
                }
            }
            array.into_any()
        }
        Node::Str(_) | Node::Null => {
            let numpy = py.import("numpy")?;
            let kwargs = PyDict::new(py);
            kwargs.set_item("dtype", "object")?;
            let col = numpy.call_method("full", (n, py.None()), Some(&kwargs))?;
            for (&r, v) in rows.iter().zip(vals) {
                match v {
                    Node::Str(s) => col.set_item(r, s)?,
                    Node::Null => col.set_item(r, py.None())?,
                    Node::Float(x) => col.set_item(r, *x)?,
                    Node::Int(x) => col.set_item(r, *x)?,
                    Node::Bool(x) => col.set_item(r, *x)?,
                    _ => return Ok(None),
                }
            }
            col
        }
        Node::Other => return Ok(None),
    };
    Ok(Some(out))
}

/// Stacks maps that share their keys (in order); `None` otherwise.
fn stack_maps<'py>(
    py: Python<'py>,
    n: usize,
    rows: &[usize],
    maps: &[&[(String, Node)]],
) -> PyResult<Option<Bound<'py, PyDict>>> {
    let first = maps[0];
    if maps.iter().any(|m| m.len() != first.len() || m.iter().zip(first).any(|(a, b)| a.0 != b.0)) {
        return Ok(None);
    }
    let out = PyDict::new(py);
    for (k, (key, _)) in first.iter().enumerate() {
        let vals: Vec<&Node> = maps.iter().map(|m| &m[k].1).collect();
        let Some(column) = stack_column(py, n, rows, &vals)? else { return Ok(None) };
        out.set_item(key, column)?;
        out.set_item(format!("_{key}"), row_mask(py, n, rows)?)?;
    }
    Ok(Some(out))
}

/// `{"true_params": ..., "_true_params": mask}` for environments `rows` (ascending) of a batch of
/// `n` with sampled scenarios `sampled`: exactly what Gymnasium's `VectorEnv._add_info` builds
/// from `{"true_params": parse_true_params(sampled_json(s))}` of each environment in turn (same
/// keys in the same order, same dtypes and values, `_key` masks at every level), built column by
/// column. `None` where the documents are irregular (then the caller takes the reference path).
pub fn stacked_true_params<'py>(
    py: Python<'py>,
    n: usize,
    rows: &[usize],
    sampled: &[&SampledScenario],
) -> PyResult<Option<Bound<'py, PyDict>>> {
    if rows.is_empty() {
        return Ok(Some(PyDict::new(py)));
    }
    let mut docs = Vec::with_capacity(sampled.len());
    for s in sampled {
        match serde_json::from_str::<Node>(&sampled_json(s)) {
            Ok(Node::Map(m)) => docs.push(m),
            _ => return Ok(None),
        }
    }
    let maps: Vec<&[(String, Node)]> = docs.iter().map(Vec::as_slice).collect();
    let Some(stacked) = stack_maps(py, n, rows, &maps)? else { return Ok(None) };
    let out = PyDict::new(py);
    out.set_item("true_params", stacked)?;
    out.set_item("_true_params", row_mask(py, n, rows)?)?;
    Ok(Some(out))
}

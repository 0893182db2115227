//! `BatchEnv`: N environments stepped in one call, with the GIL released while Rust steps.

use std::sync::Arc;

use baselines::residual::{check_action_scale, ResidualBatch};
use env_core::batch::{ActionRows, AutoresetMode, BatchEnv, StepBuffers};
use env_core::metrics::EpisodeMetrics;
use env_core::observation::OBS_DIM;
use env_core::reward::RewardTerms;
use env_core::scenario::SampledScenario;
use env_core::sensor::VelocitySource;
use numpy::{
    Element, PyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};

use crate::arrays::{check_unit_range, read_f64, refuse_masked, Spec};
use crate::baselines::PyControllerSpec;
use crate::config::{vec3_rows, PyEnvConfig};
use crate::convert::{metrics_dict, sampled_json};
use crate::env::termination_name;
use crate::errors::{batch_error, check_batch_seed, config_error, invalid_argument};
use crate::fill::{fill_bytes, STREAMING_MIN_BYTES};

/// A boolean mask (N,) with a matching (N, k) array.
type Masked<'py, T> = (Bound<'py, PyArray1<bool>>, Bound<'py, PyArray2<T>>);
/// Two (N, 3) arrays.
type Pair2<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// How one leaf of the true parameters becomes a column of the vector env's reset info: what
/// Gymnasium's `_add_info` makes of the value `parse_true_params` gives for it (a float: float64
/// (N,); a per-axis list: float64 (N, 3); an int: int64 (N,); a string: object (N,), None in the
/// rows of other environments).
enum Leaf {
    F64(fn(&SampledScenario) -> f64),
    Axes(fn(&SampledScenario) -> [f64; 3]),
    Int(fn(&SampledScenario) -> i64),
    Name(fn(&SampledScenario) -> &'static str),
}

/// A key of the true parameters (in the order of their JSON, `true_params_json`) with the key of
/// its Gymnasium mask (`_key`), and either a leaf or a nested dict.
struct Node {
    name: &'static str,
    mask_key: &'static str,
    kind: Kind,
}

enum Kind {
    Leaf(Leaf),
    Dict(&'static [Node]),
}

macro_rules! leaf {
    ($name:literal, $kind:ident, $get:expr) => {
        Node { name: $name, mask_key: concat!("_", $name), kind: Kind::Leaf(Leaf::$kind($get)) }
    };
}

macro_rules! dict {
    ($name:literal, $children:expr) => {
        Node { name: $name, mask_key: concat!("_", $name), kind: Kind::Dict($children) }
    };
}

fn velocity_name(s: &SampledScenario) -> &'static str {
    match s.sensor.velocity {
        VelocitySource::Noisy => "noisy",
        VelocitySource::FiniteDifference => "finite_difference",
    }
}

/// The reset info `{"true_params": ..., "_true_params": mask}` as a tree: the fields of
/// `SampledScenario` as serialized by `true_params_json` (same names, order and types; the test
/// `tests/test_vector_infos.py` compares the two for every scenario preset).
static TRUE_PARAMS: &[Node] = &[dict!(
    "true_params",
    &[
        dict!(
            "plant",
            &[
                dict!(
                    "inertia",
                    &[
                        leaf!("ixx", F64, |s| s.plant.inertia.ixx),
                        leaf!("iyy", F64, |s| s.plant.inertia.iyy),
                        leaf!("izz", F64, |s| s.plant.inertia.izz),
                    ]
                ),
                leaf!("viscous_nms_per_rad", Axes, |s| s.plant.viscous_nms_per_rad),
                leaf!("coulomb_nm", Axes, |s| s.plant.coulomb_nm),
                leaf!("coulomb_velocity_rad_s", F64, |s| s.plant.coulomb_velocity_rad_s),
                leaf!("torque_gain", Axes, |s| s.plant.torque_gain),
                leaf!("actuator_lag_s", F64, |s| s.plant.actuator_lag_s),
                leaf!("torque_limit_nm", Axes, |s| s.plant.torque_limit_nm),
                leaf!("unbalance_nm", F64, |s| s.plant.unbalance_nm),
            ]
        ),
        dict!(
            "disturbance",
            &[
                leaf!("sine_amplitude", Axes, |s| s.disturbance.sine_amplitude.into()),
                leaf!("sine_omega", Axes, |s| s.disturbance.sine_omega.into()),
                leaf!("sine_phase", Axes, |s| s.disturbance.sine_phase.into()),
                leaf!("step", Axes, |s| s.disturbance.step.into()),
                leaf!("step_time_s", F64, |s| s.disturbance.step_time_s),
                leaf!("impulse", Axes, |s| s.disturbance.impulse.into()),
                leaf!("impulse_time_s", F64, |s| s.disturbance.impulse_time_s),
                leaf!("impulse_duration_s", F64, |s| s.disturbance.impulse_duration_s),
                leaf!("noise_std", F64, |s| s.disturbance.noise_std),
                leaf!("noise_correlation_s", F64, |s| s.disturbance.noise_correlation_s),
            ]
        ),
        dict!(
            "sensor",
            &[
                leaf!("angle_noise_rad", F64, |s| s.sensor.angle_noise_rad),
                leaf!("rate_noise_rad_s", F64, |s| s.sensor.rate_noise_rad_s),
                leaf!("encoder_resolution_rad", F64, |s| s.sensor.encoder_resolution_rad),
                leaf!("velocity", Name, velocity_name),
                leaf!("delay_steps", Int, |s| i64::from(s.sensor.delay_steps)),
            ]
        ),
    ]
)];

/// Whether every float of `s` under `nodes` is finite. JSON writes a non-finite float as `null`,
/// which `_add_info` stores in an object array; such parameters take the JSON path instead.
fn all_finite(nodes: &[Node], s: &SampledScenario) -> bool {
    nodes.iter().all(|node| match &node.kind {
        Kind::Dict(children) => all_finite(children, s),
        Kind::Leaf(Leaf::F64(get)) => get(s).is_finite(),
        Kind::Leaf(Leaf::Axes(get)) => get(s).iter().all(|v| v.is_finite()),
        Kind::Leaf(Leaf::Int(_) | Leaf::Name(_)) => true,
    })
}

/// `col` (zero, from [`FilledArrays`]) with `value(i)` in the rows `rows`.
fn fill_rows<'py, T: Element + Copy>(
    col: Bound<'py, PyArray1<T>>,
    rows: &[usize],
    value: impl Fn(usize) -> T,
) -> PyResult<Bound<'py, PyArray1<T>>> {
    // SAFETY: `col` was just created (`FilledArrays`); nothing else can view its data yet.
    let values = unsafe { col.as_slice_mut()? };
    for &i in rows {
        values[i] = value(i);
    }
    Ok(col)
}

/// Rows per task of the parallel fill of [`FilledArrays`]: 1024 rows of every array at once
/// (449 B per row for a step's reset and metrics infos, `was_reset` and the reward terms' masks:
/// about 450 KiB), many times the cost of a task's hand-off, and still a task per thread of two
/// at N = 2048.
const FILL_ROWS_PER_TASK: usize = 1024;

/// How many filled (N,) or (N, 3) arrays of each kind an info takes from [`FilledArrays`]: zeroed
/// float64, (N, 3) float64, int64 and bool, and bool all true (`trues`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Counts {
    f64s: usize,
    axes: usize,
    i64s: usize,
    bools: usize,
    trues: usize,
}

impl std::ops::Add for Counts {
    type Output = Counts;
    fn add(self, o: Counts) -> Counts {
        Counts {
            f64s: self.f64s + o.f64s,
            axes: self.axes + o.axes,
            i64s: self.i64s + o.i64s,
            bools: self.bools + o.bools,
            trues: self.trues + o.trues,
        }
    }
}

/// The data of a C-contiguous array of N rows of `row_bytes` bytes each, for the fill with `byte`.
#[derive(Clone, Copy)]
struct RawRows {
    data: *mut u8,
    row_bytes: usize,
    byte: u8,
}

// SAFETY: `RawRows` only crosses threads in `FilledArrays::new`, whose tasks write disjoint row
// ranges of arrays that nothing else can view until every task has finished.
unsafe impl Send for RawRows {}
unsafe impl Sync for RawRows {}

/// Filled NumPy arrays for one step's info, handed out one by one: zeroed (N,) float64, int64,
/// bool and (N, 3) float64, and (N,) bool all true. They are allocated uninitialized together and
/// filled in one pass on the batch's threads with the GIL released
/// (`BatchEnv::for_each_row_range`), rather than each by `numpy.zeros` (a `calloc` memset) or a
/// copy on the calling thread: 6 MB of reset info alone at N = 16384 (336 B of columns and 30 B
/// of masks per row), about half of the calling thread's samples in a profile of the vector env's
/// step with two threads. A large info is filled with streaming stores (`fill::fill_bytes`, from
/// `STREAMING_MIN_BYTES` in all). Once the planned ones of a kind are used up, further ones are
/// allocated and filled on the spot (correct, only slower).
struct FilledArrays<'py> {
    n: usize,
    f64s: Vec<Bound<'py, PyArray1<f64>>>,
    axes: Vec<Bound<'py, PyArray2<f64>>>,
    i64s: Vec<Bound<'py, PyArray1<i64>>>,
    bools: Vec<Bound<'py, PyArray1<bool>>>,
    trues: Vec<Bound<'py, PyArray1<bool>>>,
}

impl<'py> FilledArrays<'py> {
    /// `counts` arrays of `envs.len()` rows, filled on `envs`' threads.
    fn new(py: Python<'py>, envs: &BatchEnv, counts: Counts) -> Self {
        let n = envs.len();
        // SAFETY (the five `new`): plain data, uninitialized until the fill below writes every
        // byte of every row; no element is read or shown to Python before.
        let f64s: Vec<_> = (0..counts.f64s).map(|_| unsafe { PyArray1::<f64>::new(py, n, false) }).collect();
        let axes: Vec<_> =
            (0..counts.axes).map(|_| unsafe { PyArray2::<f64>::new(py, [n, 3], false) }).collect();
        let i64s: Vec<_> = (0..counts.i64s).map(|_| unsafe { PyArray1::<i64>::new(py, n, false) }).collect();
        let bools: Vec<_> =
            (0..counts.bools).map(|_| unsafe { PyArray1::<bool>::new(py, n, false) }).collect();
        let trues: Vec<_> =
            (0..counts.trues).map(|_| unsafe { PyArray1::<bool>::new(py, n, false) }).collect();
        let zeroed = |data: *mut u8, row_bytes| RawRows { data, row_bytes, byte: 0 };
        let mut raw =
            Vec::with_capacity(counts.f64s + counts.axes + counts.i64s + counts.bools + counts.trues);
        raw.extend(f64s.iter().map(|a| zeroed(a.data().cast(), 8)));
        raw.extend(axes.iter().map(|a| zeroed(a.data().cast(), 24)));
        raw.extend(i64s.iter().map(|a| zeroed(a.data().cast(), 8)));
        raw.extend(bools.iter().map(|a| zeroed(a.data().cast(), 1)));
        // NumPy's bool is one byte, 1 for true.
        raw.extend(trues.iter().map(|a| RawRows { data: a.data().cast(), row_bytes: 1, byte: 1 }));
        if !raw.is_empty() {
            let raw = &raw;
            let streaming = n * raw.iter().map(|r| r.row_bytes).sum::<usize>() >= STREAMING_MIN_BYTES;
            py.detach(|| {
                envs.for_each_row_range(FILL_ROWS_PER_TASK, |rows| {
                    for r in raw {
                        // SAFETY: every array holds `n` C-contiguous rows of `row_bytes` bytes
                        // (made just above) and `rows` lies in 0..n; the ranges of the tasks
                        // are disjoint, so no two threads write the same byte.
                        unsafe {
                            fill_bytes(
                                r.data.add(rows.start * r.row_bytes),
                                rows.len() * r.row_bytes,
                                r.byte,
                                streaming,
                            )
                        };
                    }
                });
            });
        }
        Self { n, f64s, axes, i64s, bools, trues }
    }

    fn f64(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.f64s.pop().unwrap_or_else(|| PyArray1::zeros(py, self.n, false))
    }

    fn axes(&mut self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.axes.pop().unwrap_or_else(|| PyArray2::zeros(py, [self.n, 3], false))
    }

    fn i64(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        self.i64s.pop().unwrap_or_else(|| PyArray1::zeros(py, self.n, false))
    }

    fn bool(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.bools.pop().unwrap_or_else(|| PyArray1::zeros(py, self.n, false))
    }

    /// A mask (N,) bool, true in the rows `rows`.
    fn mask(&mut self, py: Python<'py>, rows: &[usize]) -> PyResult<Bound<'py, PyArray1<bool>>> {
        fill_rows(self.bool(py), rows, |_| true)
    }

    /// A mask (N,) bool, true but in the rows `rows`.
    fn mask_but(&mut self, py: Python<'py>, rows: &[usize]) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let mask = self.trues.pop().unwrap_or_else(|| PyArray1::from_vec(py, vec![true; self.n]));
        fill_rows(mask, rows, |_| false)
    }

    /// Whether every planned array was handed out (what the plans promise; checked in debug builds).
    fn used_up(&self) -> bool {
        self.f64s.is_empty()
            && self.axes.is_empty()
            && self.i64s.is_empty()
            && self.bools.is_empty()
            && self.trues.is_empty()
    }
}

/// `numpy.empty` and the object dtype, looked up once.
static EMPTY_OBJECTS: pyo3::sync::PyOnceLock<(Py<PyAny>, Py<PyAny>)> = pyo3::sync::PyOnceLock::new();

/// A new object array (N,) of None, as `_add_info` starts a string column (`np.full(n, None)`).
/// `numpy.empty` initializes object arrays to None (documented) in NumPy's C loop: half the time
/// of `np.full` (4 vs 8 µs at N = 4096, allocation and release), and no Rust `Vec` of `None`
/// handed over (a reference-count call per element each way under the stable ABI).
fn none_column(py: Python<'_>, n: usize) -> PyResult<Bound<'_, PyArray1<Py<PyAny>>>> {
    let (empty, dtype) = EMPTY_OBJECTS.get_or_try_init(py, || -> PyResult<_> {
        let np = py.import("numpy")?;
        Ok((np.getattr("empty")?.unbind(), numpy::dtype::<Py<PyAny>>(py).into_any().unbind()))
    })?;
    Ok(empty.bind(py).call1((n, dtype.bind(py)))?.cast_into::<PyArray1<Py<PyAny>>>()?)
}

/// The keys of `TRUE_PARAMS` and of their masks (`_key`) as interned Python strings, made once
/// (a `&str` key would be a new string, hashed anew, at every `set_item`).
static PARAM_KEYS: pyo3::sync::PyOnceLock<ParamKeys> = pyo3::sync::PyOnceLock::new();

/// Key name -> (key, mask key) as Python strings.
type ParamKeys = std::collections::HashMap<&'static str, (Py<PyString>, Py<PyString>)>;

fn param_keys(py: Python<'_>) -> &ParamKeys {
    fn add(py: Python<'_>, nodes: &[Node], keys: &mut ParamKeys) {
        for node in nodes {
            keys.entry(node.name).or_insert_with(|| {
                (PyString::intern(py, node.name).unbind(), PyString::intern(py, node.mask_key).unbind())
            });
            if let Kind::Dict(children) = &node.kind {
                add(py, children, keys);
            }
        }
    }
    PARAM_KEYS.get_or_init(py, || {
        let mut keys = std::collections::HashMap::new();
        add(py, TRUE_PARAMS, &mut keys);
        keys
    })
}

/// One column (N,) or (N, 3) of `leaf` with the values of the environments in `rows`, zero (None
/// for strings) elsewhere.
fn leaf_column<'py>(
    py: Python<'py>,
    leaf: &Leaf,
    envs: &BatchEnv,
    rows: &[usize],
    filled: &mut FilledArrays<'py>,
) -> PyResult<Bound<'py, PyAny>> {
    let n = envs.len();
    let sampled = |i: usize| envs.env(i).sampled();
    Ok(match leaf {
        Leaf::F64(get) => fill_rows(filled.f64(py), rows, |i| get(&sampled(i)))?.into_any(),
        Leaf::Axes(get) => {
            let col = filled.axes(py);
            // SAFETY: `col` was just created (`FilledArrays`); nothing else can view its data yet.
            let values = unsafe { col.as_slice_mut()? };
            for &i in rows {
                values[3 * i..3 * i + 3].copy_from_slice(&get(&sampled(i)));
            }
            col.into_any()
        }
        Leaf::Int(get) => fill_rows(filled.i64(py), rows, |i| get(&sampled(i)))?.into_any(),
        Leaf::Name(get) => {
            let col = none_column(py, n)?;
            // SAFETY: `col` was just created here; nothing else can view its data yet. Its
            // elements are valid references (None); each assignment releases the one it replaces.
            let values = unsafe { col.as_slice_mut()? };
            for &i in rows {
                values[i] = PyString::intern(py, get(&sampled(i))).into_any().unbind();
            }
            col.into_any()
        }
    })
}

/// The zeroed arrays the dict of `nodes` takes (see `params_dict`): a mask per key, a column per
/// numeric leaf.
fn params_counts(nodes: &[Node]) -> Counts {
    nodes.iter().fold(Counts::default(), |c, node| {
        let own = match &node.kind {
            Kind::Dict(children) => params_counts(children),
            Kind::Leaf(Leaf::F64(_)) => Counts { f64s: 1, ..Counts::default() },
            Kind::Leaf(Leaf::Axes(_)) => Counts { axes: 1, ..Counts::default() },
            Kind::Leaf(Leaf::Int(_)) => Counts { i64s: 1, ..Counts::default() },
            Kind::Leaf(Leaf::Name(_)) => Counts::default(),
        };
        c + own + Counts { bools: 1, ..Counts::default() }
    })
}

/// The dict of `nodes` for the environments in `rows` (ascending), each key followed by its mask
/// (a mask array of its own per key, as `_add_info` allocates one per key).
fn params_dict<'py>(
    py: Python<'py>,
    nodes: &[Node],
    envs: &BatchEnv,
    rows: &[usize],
    filled: &mut FilledArrays<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let keys = param_keys(py);
    for node in nodes {
        let value = match &node.kind {
            Kind::Dict(children) => params_dict(py, children, envs, rows, filled)?.into_any(),
            Kind::Leaf(leaf) => leaf_column(py, leaf, envs, rows, filled)?,
        };
        let (key, mask_key) = &keys[node.name];
        d.set_item(key.bind(py), value)?;
        d.set_item(mask_key.bind(py), filled.mask(py, rows)?)?;
    }
    Ok(d)
}

/// Whether the reset info of the environments in `rows` takes the native path (every parameter
/// finite; see `true_params_info`).
fn params_native(envs: &BatchEnv, rows: &[usize]) -> bool {
    rows.iter().all(|&i| all_finite(TRUE_PARAMS, &envs.env(i).sampled()))
}

/// The zeroed arrays `true_params_info` takes for the environments in `rows`, given whether their
/// info takes the native path (`params_native`, checked once by the caller).
fn true_params_counts(rows: &[usize], native: bool) -> Counts {
    if rows.is_empty() || !native {
        Counts::default()
    } else {
        params_counts(TRUE_PARAMS)
    }
}

/// The reset info of the environments in `rows` (ascending): `{}` when `rows` is empty, None when
/// a parameter is not finite (the caller then takes the JSON path), else `{"true_params": {...},
/// "_true_params": mask}`, exactly what Gymnasium's `_add_info` builds from `parse_true_params`
/// of each environment. `native` is `params_native(envs, rows)`.
fn true_params_info<'py>(
    py: Python<'py>,
    envs: &BatchEnv,
    rows: &[usize],
    native: bool,
    filled: &mut FilledArrays<'py>,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    if !native {
        return Ok(None);
    }
    if rows.is_empty() {
        return Ok(Some(PyDict::new(py)));
    }
    params_dict(py, TRUE_PARAMS, envs, rows, filled).map(Some)
}

/// The metric names and their mask keys (`_name`) as Python strings, made once.
static METRIC_KEYS: pyo3::sync::PyOnceLock<Vec<(Py<PyString>, Py<PyString>)>> = pyo3::sync::PyOnceLock::new();

/// The zeroed arrays `episode_metrics_info` takes: a column per metric (`failed` bool, `steps`
/// int64, the rest float64), a mask per metric and the `_episode_metrics` mask.
fn metrics_counts() -> Counts {
    let names = EpisodeMetrics::NAMES;
    let ints = names.iter().filter(|&&name| name == "steps").count();
    let flags = names.iter().filter(|&&name| name == "failed").count();
    Counts { f64s: names.len() - ints - flags, axes: 0, i64s: ints, bools: flags + names.len() + 1, trues: 0 }
}

/// The `episode_metrics` info of the environments whose episode ended in the last step, looked up
/// only among the rows `ended` (the others have no final metrics; `with_metrics` is scratch):
/// `(mask (N,) bool, {name: column, "_name": mask, ...})` in the order of `METRIC_NAMES`, `failed`
/// bool, `steps` int64, the rest float64, zero in the rows of other environments.
fn episode_metrics_info<'py>(
    py: Python<'py>,
    envs: &BatchEnv,
    ended: &[usize],
    with_metrics: &mut Vec<usize>,
    filled: &mut FilledArrays<'py>,
) -> PyResult<(Bound<'py, PyArray1<bool>>, Bound<'py, PyDict>)> {
    with_metrics.clear();
    with_metrics.extend(ended.iter().copied().filter(|&i| envs.final_metrics(i).is_some()));
    let keys = METRIC_KEYS.get_or_init(py, || {
        EpisodeMetrics::NAMES
            .iter()
            .map(|name| {
                (PyString::intern(py, name).unbind(), PyString::new(py, &format!("_{name}")).unbind())
            })
            .collect()
    });
    let d = PyDict::new(py);
    for (k, name) in EpisodeMetrics::NAMES.iter().enumerate() {
        let value = |i: usize| envs.final_metrics(i).map(|m| m.to_array()[k]);
        let col = match *name {
            "failed" => fill_rows(filled.bool(py), ended, |i| value(i).is_some_and(|v| v != 0.0))?.into_any(),
            // As NumPy's astype(int64) of the float64 metric: truncation.
            "steps" => fill_rows(filled.i64(py), ended, |i| value(i).map_or(0, |v| v as i64))?.into_any(),
            _ => fill_rows(filled.f64(py), ended, |i| value(i).unwrap_or(0.0))?.into_any(),
        };
        let (key, mask_key) = &keys[k];
        d.set_item(key.bind(py), col)?;
        d.set_item(mask_key.bind(py), filled.mask(py, with_metrics)?)?;
    }
    Ok((filled.mask(py, with_metrics)?, d))
}

/// A new C-ordered float32 array of `dims`, its data left as NumPy's allocator returned it (no
/// memset). Every element must be written before Python code can see the array.
fn uninit_f32<'py, D, ID>(py: Python<'py>, dims: ID) -> Bound<'py, PyArray<f32, D>>
where
    D: numpy::ndarray::Dimension,
    ID: numpy::ndarray::IntoDimension<Dim = D>,
{
    // SAFETY: f32 is plain data (dropping the array reads nothing); the caller writes every
    // element before the array reaches Python (see `step_arrays`).
    unsafe { PyArray::<f32, D>::new(py, dims, false) }
}

/// The actions of one step as `step_arrays` hands them to the batch: the caller's own array, read
/// in place by the stepping threads, or the float64 copy `read_actions` made.
enum StepActions<'py> {
    /// A C-contiguous float32 array of shape (N, 3) whose values passed the check.
    F32(PyReadonlyArray2<'py, f32>),
    /// A C-contiguous float64 array of shape (N, 3) whose values passed the check.
    F64(PyReadonlyArray2<'py, f64>),
    /// Anything else, converted, checked (or clipped) into the binding's buffer.
    Copied,
}

impl StepActions<'_> {
    /// The rows the batch reads: the caller's values (clipped as they are read with `clip`), or
    /// `copy`.
    fn rows<'a>(&'a self, copy: &'a [f64], clip: bool) -> ActionRows<'a> {
        let in_place = match self {
            // `read_actions` only keeps C-contiguous views, whose `as_slice` is `Ok`.
            StepActions::F32(view) => ActionRows::f32(view.as_slice().expect("C-contiguous")),
            StepActions::F64(view) => ActionRows::f64(view.as_slice().expect("C-contiguous")),
            StepActions::Copied => return ActionRows::f64(copy),
        };
        if clip {
            in_place.clipped()
        } else {
            in_place
        }
    }
}

/// Reads the normalized actions (N, 3), checking them as [`read_f64`] and [`check_unit_range`] do
/// (or clipping them to [-1, 1] with `clip`).
///
/// A C-contiguous float32 or float64 array of the right shape (what the vector env gets) is read
/// in place: one pass checks range and finiteness together (clip: finiteness), and the stepping
/// threads read the rows from the array itself (clipping them as they read with `clip`), so the
/// binding keeps no copy of 24 bytes per environment. Anything else, and every input that fails
/// the check, goes the general way into `copy`, so that the error and its message are exactly
/// those of `read_f64` then `check_unit_range`.
///
/// Like NumPy's own functions that release the GIL, the step reads the array while other Python
/// threads may run: writing to it from another thread during `step` is a data race on the values.
fn read_actions<'py>(
    actions: &Bound<'py, PyAny>,
    n: usize,
    clip: bool,
    copy: &mut Vec<f64>,
) -> PyResult<StepActions<'py>> {
    // The fast path below casts to an ndarray, which a masked array is: refuse it first.
    refuse_masked(actions, "actions")?;
    fn passes<T: Copy + Into<f64>>(values: &[T], clip: bool) -> bool {
        if clip {
            values.iter().fold(true, |ok, &v| ok & v.into().is_finite())
        } else {
            // In [-1, 1] implies finite (NaN and ±inf fail the comparison).
            values.iter().fold(true, |ok, &v| ok & (-1.0..=1.0).contains(&v.into()))
        }
    }
    fn in_place<'py, T: Element + Copy + Into<f64>>(
        actions: &Bound<'py, PyAny>,
        n: usize,
        clip: bool,
    ) -> Option<PyReadonlyArray2<'py, T>> {
        let array = actions.cast::<PyArray2<T>>().ok()?;
        if array.shape() != [n, 3] {
            return None;
        }
        let view = array.try_readonly().ok()?;
        // `as_slice` of a readonly array is `Ok` for C and Fortran order alike; only C order
        // is the logical order (see `arrays::copy_typed`).
        if !view.is_c_contiguous() {
            return None;
        }
        passes(view.as_slice().ok()?, clip).then_some(view)
    }
    if let Some(view) = in_place::<f32>(actions, n, clip) {
        return Ok(StepActions::F32(view));
    }
    if let Some(view) = in_place::<f64>(actions, n, clip) {
        return Ok(StepActions::F64(view));
    }
    let shape = read_f64(actions, &Spec { name: "actions", shape: &[Some(n), Some(3)], labels: &[] }, copy)?;
    check_unit_range("actions", copy, &shape, clip)?;
    Ok(StepActions::Copied)
}

/// Appends to `out` the rows (ascending) where `a` or `b` is true, skipping each block of 64 rows
/// where neither is after one branch-free OR over it (a step ends few of its episodes: the
/// row-by-row filter was about 4 % of the calling thread's samples in a profile at N = 16384 with
/// two threads).
fn rows_where_either(a: &[bool], b: &[bool], out: &mut Vec<usize>) {
    const BLOCK: usize = 64;
    for (k, (x, y)) in a.chunks(BLOCK).zip(b.chunks(BLOCK)).enumerate() {
        if x.iter().zip(y).fold(false, |any, (&p, &q)| any | p | q) {
            out.extend((0..x.len()).filter(|&j| x[j] || y[j]).map(|j| k * BLOCK + j));
        }
    }
}

/// Most environments in one batch.
const MAX_ENVS: usize = 1 << 20;

/// Bytes of the binding's own buffers per environment, reported by `env_state_breakdown`: none.
/// The batch reads a vector env's actions in place (`read_actions`); the float64 copies of
/// actions in any other form and of torque offsets grow only when a step is given them.
pub const BUFFER_BYTES_PER_ENV: usize = 0;

fn mode_name(mode: AutoresetMode) -> &'static str {
    match mode {
        AutoresetMode::NextStep => "next_step",
        AutoresetMode::SameStep => "same_step",
        AutoresetMode::Disabled => "disabled",
    }
}

/// N environments sharing one configuration; environment i is seeded with `seed + i`.
///
/// `autoreset_mode`: `next_step` (Gymnasium's default: the step after an episode ends resets
/// that environment and ignores its action), `same_step` (reset within the ending step, the final
/// observation kept aside, as stable-baselines3 expects) or `disabled`. `threads`: 1 steps on the
/// calling thread, 0 uses every core, k > 1 a dedicated pool of k threads; results are identical
/// for any thread count. Every call returns fresh NumPy arrays. The action scale and the residual
/// controllers are `baselines::residual::ResidualBatch`'s.
#[pyclass(name = "BatchEnv", module = "spherical_gym._native")]
pub struct PyBatchEnv {
    batch: ResidualBatch,
    config: PyEnvConfig,
    action_clip: bool,
    seed: u64,
    actions: Vec<f64>,
    offsets: Vec<f64>,
    /// Scratch of `step_with_info`: the rows whose episode ended in the step, the rows whose true
    /// parameters are reported, and the ended rows with final metrics.
    ended_rows: Vec<usize>,
    /// The rows that terminated in the last step with their termination codes (ascending).
    terminated_codes: Vec<(usize, u8)>,
    info_rows: Vec<usize>,
    metric_rows: Vec<usize>,
    /// Whether `ended_rows` holds the rows that ended in the last successful step less those reset
    /// since (in next-step mode exactly the environments whose episode is over; an episode ends
    /// only in a step). Then `step_with_info` finds the environments that next-step autoreset
    /// resets among them instead of reading every slot.
    ended_known: bool,
}

impl PyBatchEnv {
    /// The environments.
    fn envs(&self) -> &BatchEnv {
        self.batch.batch()
    }

    fn check_index(&self, index: usize) -> PyResult<()> {
        if index < self.envs().len() {
            Ok(())
        } else {
            Err(invalid_argument(
                "index",
                index,
                &format!("an integer in [0, {}]", self.envs().len().saturating_sub(1)),
            ))
        }
    }

    fn obs_array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.envs().len();
        let obs = PyArray2::<f32>::zeros(py, [n, OBS_DIM], false);
        {
            let mut rw = obs.readwrite();
            self.envs().write_observations(rw.as_slice_mut()?).map_err(batch_error)?;
        }
        Ok(obs)
    }

    fn metrics_rows<'py>(
        &self,
        py: Python<'py>,
        get: impl Fn(usize) -> Option<EpisodeMetrics>,
    ) -> PyResult<Masked<'py, f64>> {
        let n = self.envs().len();
        let names = EpisodeMetrics::NAMES.len();
        let mut mask = vec![false; n];
        let mut values = vec![0.0; n * names];
        for (i, (m, row)) in mask.iter_mut().zip(values.chunks_exact_mut(names)).enumerate() {
            if let Some(metrics) = get(i) {
                *m = true;
                row.copy_from_slice(&metrics.to_array());
            }
        }
        Ok((PyArray1::from_vec(py, mask), PyArray1::from_vec(py, values).reshape([n, names])?))
    }
    /// Validates `actions` (and `offsets`), steps every environment (each writing its rows on the
    /// thread that steps it, without the GIL) and returns the six output arrays of `step`.
    fn step_arrays<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        offsets: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<[Bound<'py, PyAny>; 6]> {
        let n = self.envs().len();
        let step_actions = read_actions(actions, n, self.action_clip, &mut self.actions)?;
        let with_offsets = match offsets {
            Some(o) if !o.is_none() => {
                read_f64(
                    o,
                    &Spec { name: "offsets", shape: &[Some(n), Some(3)], labels: &[] },
                    &mut self.offsets,
                )?;
                true
            }
            _ => false,
        };
        let terms = RewardTerms::NAMES.len();
        // The float32 outputs are left unfilled (no memset of 124 bytes per environment on the
        // calling thread): `step_into` writes every element of every row (`Slot::write_row`), on
        // the stepping threads, and on an error the arrays are dropped unread. The flags are
        // zeroed (2 bytes per environment) so that a bool never holds another bit pattern.
        let obs = uninit_f32(py, [n, OBS_DIM]);
        let rewards = uninit_f32(py, n);
        let reward_terms = uninit_f32(py, [n, terms]);
        let terminated = PyArray1::<bool>::zeros(py, n, false);
        let truncated = PyArray1::<bool>::zeros(py, n, false);
        let termination = PyArray1::<u8>::zeros(py, n, false);
        {
            // SAFETY: the six arrays were just created here; nothing else can view their data
            // while these slices live (the GIL is released only around `step_into`, and no
            // Python code has seen the arrays yet). The float32 ones hold whatever NumPy's
            // allocator returned (any bit pattern is a valid f32) until `step_into` writes them.
            // `uninit_f32` arrays are C-contiguous and own their `len()` elements.
            let out = unsafe {
                StepBuffers {
                    obs: std::slice::from_raw_parts_mut(obs.data(), obs.len()),
                    rewards: std::slice::from_raw_parts_mut(rewards.data(), rewards.len()),
                    terminated: terminated.as_slice_mut()?,
                    truncated: truncated.as_slice_mut()?,
                    reward_terms: std::slice::from_raw_parts_mut(reward_terms.data(), reward_terms.len()),
                    termination: termination.as_slice_mut()?,
                }
            };
            let (batch, o) = (&mut self.batch, &self.offsets);
            let a = step_actions.rows(&self.actions, self.action_clip);
            // A failed step may have stepped some environments: forget which are over.
            self.ended_known = false;
            py.detach(|| batch.step_into(a, with_offsets.then_some(o.as_slice()), out))
                .map_err(batch_error)?;
            // SAFETY: as above (the step's slices are gone; these are the only views).
            let (te, tr, tc) =
                unsafe { (terminated.as_slice()?, truncated.as_slice()?, termination.as_slice()?) };
            self.ended_rows.clear();
            rows_where_either(te, tr, &mut self.ended_rows);
            self.terminated_codes.clear();
            self.terminated_codes.extend(self.ended_rows.iter().filter(|&&i| te[i]).map(|&i| (i, tc[i])));
            self.ended_known = true;
        }
        Ok([
            obs.into_any(),
            rewards.into_any(),
            terminated.into_any(),
            truncated.into_any(),
            reward_terms.into_any(),
            termination.into_any(),
        ])
    }
}

#[pymethods]
impl PyBatchEnv {
    /// `n` environments with configuration `config`; environment i is seeded with `seed + i`.
    #[new]
    #[pyo3(signature = (
        config, n, seed = 0, autoreset_mode = "next_step", threads = 1, action_clip = false, action_scale = 1.0,
        residual = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        config: PyEnvConfig,
        n: usize,
        seed: u64,
        autoreset_mode: &str,
        threads: usize,
        action_clip: bool,
        action_scale: f64,
        residual: Option<PyControllerSpec>,
    ) -> PyResult<Self> {
        check_action_scale(action_scale).map_err(config_error)?;
        if !(1..=MAX_ENVS).contains(&n) {
            return Err(invalid_argument("n", n, &format!("an integer in [1, {MAX_ENVS}]")));
        }
        env_core::batch::check_threads(threads).map_err(batch_error)?;
        check_batch_seed(seed, n, "n")?;
        let mode = AutoresetMode::parse(autoreset_mode).map_err(config_error)?;
        let shared = Arc::clone(&config.inner);
        let batch = py.detach(|| BatchEnv::new(shared, n, seed, mode, threads)).map_err(batch_error)?;
        let batch = ResidualBatch::new(batch, action_scale, residual.as_ref().map(|s| &s.inner))
            .map_err(config_error)?;
        Ok(Self {
            batch,
            config,
            action_clip,
            seed,
            actions: Vec::new(),
            offsets: Vec::new(),
            ended_rows: Vec::with_capacity(n),
            terminated_codes: Vec::with_capacity(n),
            info_rows: Vec::with_capacity(n),
            metric_rows: Vec::with_capacity(n),
            ended_known: false,
        })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs().len()
    }

    fn __len__(&self) -> usize {
        self.envs().len()
    }

    /// Thread setting given at construction.
    #[getter]
    fn threads(&self) -> usize {
        self.envs().threads()
    }

    /// The autoreset mode: `next_step`, `same_step` or `disabled`.
    #[getter]
    fn autoreset_mode(&self) -> &'static str {
        mode_name(self.envs().autoreset_mode())
    }

    /// The seed given at construction.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// Whether out-of-range actions are clipped (else rejected).
    #[getter]
    fn action_clip(&self) -> bool {
        self.action_clip
    }

    /// Scale s of the applied actions (τ = offset + s·a·τ_max).
    #[getter]
    fn action_scale(&self) -> f64 {
        self.batch.action_scale()
    }

    /// The residual controller's spec (residual action mode), or None.
    #[getter]
    fn residual(&self) -> Option<PyControllerSpec> {
        self.batch.spec().map(|spec| PyControllerSpec { inner: spec.clone() })
    }

    /// The configuration.
    #[getter]
    fn config(&self) -> PyEnvConfig {
        self.config.clone()
    }

    /// Resets every environment; with `seed`, environment i is reseeded with `seed + i`.
    /// Returns the observations (N, 26) float32.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        if let Some(seed) = seed {
            check_batch_seed(seed, self.envs().len(), "n")?;
        }
        let batch = self.batch.batch_mut();
        py.detach(|| batch.reset(seed));
        self.ended_rows.clear();
        self.ended_known = true;
        self.obs_array(py)
    }

    /// Resets environment `index` (reseeding it with `seed` when given); returns its observation.
    #[pyo3(signature = (index, seed = None))]
    fn reset_one<'py>(
        &mut self,
        py: Python<'py>,
        index: usize,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        self.check_index(index)?;
        self.batch.batch_mut().reset_one(index, seed);
        self.ended_rows.retain(|&i| i != index);
        Ok(PyArray1::from_slice(py, self.envs().env(index).observation()))
    }

    /// Steps every environment with normalized `actions` (N, 3) and optional torque `offsets`
    /// (N, 3) in N·m. Returns `(obs (N, 26) float32, rewards (N,) float32, terminated (N,) bool,
    /// truncated (N,) bool, reward_terms (N, 5) float32, termination (N,) uint8)`; termination
    /// codes index `TERMINATION_NAMES`.
    #[pyo3(signature = (actions, offsets = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        offsets: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        PyTuple::new(py, self.step_arrays(py, actions, offsets)?)
    }

    /// `step` plus, in the same call, what the vector env's info needs (so that it reads no
    /// per-environment state afterwards): returns the six arrays of `step` followed by
    ///
    /// - `was_reset` (N,) bool: as `was_reset()` (all False unless next-step autoreset);
    /// - `episode_metrics`: None if no episode ended in the step, else `(mask (N,) bool, info)`,
    ///   `info` the per-metric columns with their `_name` masks of `final_metrics()` (`failed`
    ///   bool, `steps` int64, the rest float64);
    /// - `reset_info`: the true-parameter info (see `true_params_info`) of the environments whose
    ///   new episode started in the step (next-step: the reset ones; same-step: the ended ones;
    ///   disabled: none, `{}`); None where the JSON path must build it;
    /// - `termination`: None if no environment terminated in the step, else `(mask (N,) bool,
    ///   reasons)`, `mask` a copy of `terminated` and `reasons` an object array (N,) of the
    ///   termination reasons (`TERMINATION_NAMES[code]`) of the terminated environments, None in
    ///   the others' rows (the info's `termination`, as `_add_info` builds it);
    /// - `stepped`: a tuple of 1 + `len(REWARD_TERM_NAMES)` distinct masks (N,) bool, each true
    ///   but in the rows of `reset_info` (the info's `_reward_terms` and the masks of its terms).
    ///
    /// The masks are filled with the info's zeroed arrays on the batch's threads, instead of by
    /// NumPy copies and negations on the calling thread.
    #[pyo3(signature = (actions, offsets = None))]
    fn step_with_info<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        offsets: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let mode = self.envs().autoreset_mode();
        // The environments over before this step: only they can be reset by it (next-step).
        self.info_rows.clear();
        if self.ended_known {
            self.info_rows.extend_from_slice(&self.ended_rows);
        }
        let over_known = self.ended_known;
        let arrays = self.step_arrays(py, actions, offsets)?;
        let n = self.envs().len();
        match mode {
            AutoresetMode::NextStep => {
                let envs = self.batch.batch();
                if over_known {
                    self.info_rows.retain(|&i| envs.was_reset(i));
                } else {
                    self.info_rows.clear();
                    self.info_rows.extend((0..n).filter(|&i| envs.was_reset(i)));
                }
            }
            AutoresetMode::SameStep => {
                self.info_rows.clear();
                self.info_rows.extend_from_slice(&self.ended_rows);
            }
            AutoresetMode::Disabled => self.info_rows.clear(),
        }
        let envs = self.batch.batch();
        // Every filled array of the info at once, filled on the stepping threads: `was_reset`, the
        // termination mask, the reward terms' masks, the metrics and the true parameters.
        let metrics_planned = if self.ended_rows.is_empty() { Counts::default() } else { metrics_counts() };
        let native_params = params_native(envs, &self.info_rows);
        let stepped_masks = 1 + RewardTerms::NAMES.len();
        let planned = Counts {
            bools: 1 + usize::from(!self.terminated_codes.is_empty()),
            trues: stepped_masks,
            ..Counts::default()
        } + metrics_planned
            + true_params_counts(&self.info_rows, native_params);
        let mut filled = FilledArrays::new(py, envs, planned);
        let was_reset =
            if mode == AutoresetMode::NextStep { filled.mask(py, &self.info_rows)? } else { filled.bool(py) };
        let stepped =
            (0..stepped_masks).map(|_| filled.mask_but(py, &self.info_rows)).collect::<PyResult<Vec<_>>>()?;
        let metrics = if self.ended_rows.is_empty() {
            py.None().into_bound(py)
        } else {
            episode_metrics_info(py, envs, &self.ended_rows, &mut self.metric_rows, &mut filled)?
                .into_pyobject(py)?
                .into_any()
        };
        let reset_info = true_params_info(py, envs, &self.info_rows, native_params, &mut filled)?;
        let termination_info = if self.terminated_codes.is_empty() {
            py.None().into_bound(py)
        } else {
            let mask = filled.bool(py);
            let col = none_column(py, n)?;
            // SAFETY: `mask` and `col` were just created here; nothing else can view their data
            // yet. The elements of `col` are valid references (None); each assignment releases
            // the one it replaces.
            let (flags, values) = unsafe { (mask.as_slice_mut()?, col.as_slice_mut()?) };
            for &(i, code) in &self.terminated_codes {
                flags[i] = true;
                values[i] = PyString::intern(py, termination_name(code)).into_any().unbind();
            }
            (mask, col).into_pyobject(py)?.into_any()
        };
        debug_assert!(filled.used_up(), "step_with_info planned more arrays than it used");
        let [obs, rewards, terminated, truncated, reward_terms, termination] = arrays;
        PyTuple::new(
            py,
            [
                obs,
                rewards,
                terminated,
                truncated,
                reward_terms,
                termination,
                was_reset.into_any(),
                metrics,
                reset_info.map_or_else(|| py.None().into_bound(py), Bound::into_any),
                termination_info,
                PyTuple::new(py, stepped)?.into_any(),
            ],
        )
    }

    /// The reset info of the environments in `mask` ((N,) bool) as the vector env reports it:
    /// `{}` if none, else `{"true_params": {...}, "_true_params": mask}` with the parameters as
    /// columns (float64 (N,) or (N, 3), int64, object for names; zero or None in other rows) and
    /// a `_key` mask per key, exactly what Gymnasium's `_add_info` builds from `parse_true_params`
    /// of each. None when a parameter is not finite (JSON writes it as null; then use
    /// `true_params_json`).
    fn true_params_info<'py>(
        &self,
        py: Python<'py>,
        mask: PyReadonlyArray1<'py, bool>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let n = self.envs().len();
        let mask: Vec<bool> = mask.as_array().iter().copied().collect();
        if mask.len() != n {
            return Err(invalid_argument("mask", mask.len(), &format!("a bool array of shape ({n},)")));
        }
        let rows: Vec<usize> = (0..n).filter(|&i| mask[i]).collect();
        let native = params_native(self.envs(), &rows);
        let mut filled = FilledArrays::new(py, self.envs(), true_params_counts(&rows, native));
        true_params_info(py, self.envs(), &rows, native, &mut filled)
    }

    /// Current observations (N, 26) float32.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.obs_array(py)
    }

    /// Final observations of the episodes that ended in the last step (same-step autoreset):
    /// `(mask (N,) bool, obs (N, 26) float32)`, rows without a final observation zero.
    fn final_observations<'py>(&self, py: Python<'py>) -> PyResult<Masked<'py, f32>> {
        let n = self.envs().len();
        let mut mask = vec![false; n];
        let mut obs = vec![0f32; n * OBS_DIM];
        for (i, (m, row)) in mask.iter_mut().zip(obs.chunks_exact_mut(OBS_DIM)).enumerate() {
            if let Some(f) = self.envs().final_observation(i) {
                *m = true;
                row.copy_from_slice(f);
            }
        }
        Ok((PyArray1::from_vec(py, mask), PyArray1::from_vec(py, obs).reshape([n, OBS_DIM])?))
    }

    /// Metrics of the episodes that ended in the last step: `(mask (N,) bool, metrics (N, 9)
    /// float64)` with columns in the order of `METRIC_NAMES`, rows of other environments zero.
    fn final_metrics<'py>(&self, py: Python<'py>) -> PyResult<Masked<'py, f64>> {
        self.metrics_rows(py, |i| self.envs().final_metrics(i))
    }

    /// Metrics of the running episodes so far, `(N, 9)` float64 (see `final_metrics`).
    fn running_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(self.metrics_rows(py, |i| Some(self.envs().env(i).running_metrics()))?.1)
    }

    /// Metrics of environment `index`'s episode that ended last as a dict (kept through resets
    /// until its next episode's first step), or None.
    fn episode_metrics<'py>(
        &self,
        py: Python<'py>,
        index: usize,
    ) -> PyResult<Option<Bound<'py, pyo3::types::PyDict>>> {
        self.check_index(index)?;
        self.envs().env(index).last_episode_metrics().map(|m| metrics_dict(py, &m)).transpose()
    }

    /// Which environments the last step reset instead of stepping (next-step autoreset), (N,) bool.
    fn was_reset<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        let mask: Vec<bool> = (0..self.envs().len()).map(|i| self.envs().was_reset(i)).collect();
        PyArray1::from_vec(py, mask)
    }

    /// Which environments' episodes are over (terminated or truncated, not yet reset), (N,) bool.
    fn done<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        let mask: Vec<bool> = (0..self.envs().len()).map(|i| self.envs().env(i).is_done()).collect();
        PyArray1::from_vec(py, mask)
    }

    /// Control steps taken in every environment's current episode, (N,) uint32.
    fn step_indices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        let steps: Vec<u32> = (0..self.envs().len()).map(|i| self.envs().env(i).step_index()).collect();
        PyArray1::from_vec(py, steps)
    }

    /// Torques applied in the last step (after saturation), (N, 3) float64, N·m.
    fn applied_torques<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<_> = (0..self.envs().len()).map(|i| self.envs().env(i).applied_torque()).collect();
        vec3_rows(py, &rows)
    }

    /// True states `(q (N, 3), qd (N, 3))`, float64.
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Pair2<'py>> {
        let n = self.envs().len();
        let q: Vec<_> = (0..n).map(|i| self.envs().env(i).state().q).collect();
        let qd: Vec<_> = (0..n).map(|i| self.envs().env(i).state().qd).collect();
        Ok((vec3_rows(py, &q)?, vec3_rows(py, &qd)?))
    }

    /// References `(q_d, qd_d, qdd_d)`, three (N, 3) float64 arrays.
    fn references<'py>(&self, py: Python<'py>) -> PyResult<[Bound<'py, PyArray2<f64>>; 3]> {
        let n = self.envs().len();
        let r: Vec<_> = (0..n).map(|i| self.envs().env(i).reference()).collect();
        let q: Vec<_> = r.iter().map(|r| r.q).collect();
        let qd: Vec<_> = r.iter().map(|r| r.qd).collect();
        let qdd: Vec<_> = r.iter().map(|r| r.qdd).collect();
        Ok([vec3_rows(py, &q)?, vec3_rows(py, &qd)?, vec3_rows(py, &qdd)?])
    }

    /// The true parameters of environment `index`'s current episode, as JSON.
    fn true_params_json(&self, index: usize) -> PyResult<String> {
        self.check_index(index)?;
        Ok(sampled_json(&self.envs().env(index).sampled()))
    }

    fn __repr__(&self) -> String {
        format!(
            "BatchEnv(scenario={:?}, n={}, autoreset_mode={:?}, threads={})",
            self.config.inner.scenario.name,
            self.envs().len(),
            mode_name(self.envs().autoreset_mode()),
            self.envs().threads()
        )
    }
}

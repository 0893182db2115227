//! Plant functions: the rotor's dynamics terms and the open-loop simulator (`env_core::simulate`).
//!
//! Every function takes q (and q̇, τ) either as one 3-vector `(3,)` or a batch `(N, 3)` and
//! returns the matching shape. The inertia is `(Ixx, Iyy, Izz)` in kg·m² (default the design's
//! rotor, 4.0e-3, 4.0e-3, 2.5e-3).

use env_core::dynamics::{self, Inertia};
use env_core::params::PlantParams;
use env_core::simulate::SimulateOptions;
use env_core::{Mat3, Vec3};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;

use crate::arrays::{read_f64, read_vec3, read_vec3_rows, Spec};
use crate::config::{vec3_rows, PyEnvConfig};
use crate::errors::{config_error, invalid_argument};

/// Angles and rates along a simulated trajectory, (T+1, 3) each.
type Trajectory<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

fn read_inertia(inertia: Option<&Bound<'_, PyAny>>) -> PyResult<Inertia> {
    let Some(obj) = inertia.filter(|o| !o.is_none()) else {
        return Ok(Inertia::DEFAULT);
    };
    let v = read_vec3(obj, "inertia")?;
    let inertia = Inertia { ixx: v.x, iyy: v.y, izz: v.z };
    inertia.validate().map_err(|e| config_error(e.within("inertia")))?;
    Ok(inertia)
}

/// Matrices (3, 3) or (N, 3, 3).
fn matrices<'py>(py: Python<'py>, mats: &[Mat3], batched: bool) -> PyResult<Bound<'py, PyAny>> {
    // nalgebra is column-major: write row by row.
    let flat: Vec<f64> = mats.iter().flat_map(|m| (0..9).map(move |k| m[(k / 3, k % 3)])).collect();
    let arr = PyArray1::from_vec(py, flat);
    if batched {
        Ok(arr.reshape([mats.len(), 3, 3])?.into_any())
    } else {
        Ok(arr.reshape([3, 3])?.into_any())
    }
}

fn vectors<'py>(py: Python<'py>, rows: &[Vec3], batched: bool) -> PyResult<Bound<'py, PyAny>> {
    if batched {
        Ok(vec3_rows(py, rows)?.into_any())
    } else {
        Ok(PyArray1::from_slice(py, rows[0].as_slice()).into_any())
    }
}

/// Reads companion arguments with the same batch layout as `q`.
fn same_rows(obj: &Bound<'_, PyAny>, name: &str, n: usize, batched: bool) -> PyResult<Vec<Vec3>> {
    let (rows, b) = read_vec3_rows(obj, name)?;
    if b != batched || rows.len() != n {
        let expected = if batched { format!("({n}, 3)") } else { "(3,)".to_string() };
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "`{name}` must have the same shape as `q`, {expected}"
        )));
    }
    Ok(rows)
}

/// Evaluates a configuration-dependent matrix for one (3,) or N (N, 3) angle vectors.
fn matrix_of_angles<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    inertia: Option<&Bound<'py, PyAny>>,
    matrix: fn(&Vec3, &Inertia) -> Mat3,
) -> PyResult<Bound<'py, PyAny>> {
    let inertia = read_inertia(inertia)?;
    let (qs, batched) = read_vec3_rows(q, "q")?;
    let mats: Vec<Mat3> = qs.iter().map(|q| matrix(q, &inertia)).collect();
    matrices(py, &mats, batched)
}

/// Mass matrix H(q) = EᵀJE, (3, 3) or (N, 3, 3).
#[pyfunction]
#[pyo3(signature = (q, inertia = None))]
pub fn mass_matrix<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    inertia: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    matrix_of_angles(py, q, inertia, dynamics::mass_matrix)
}

/// Coriolis matrix B(q), coefficients of v_b = [α̇β̇, α̇γ̇, β̇γ̇], (3, 3) or (N, 3, 3).
#[pyfunction]
#[pyo3(signature = (q, inertia = None))]
pub fn coriolis_matrix<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    inertia: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    matrix_of_angles(py, q, inertia, dynamics::coriolis_matrix)
}

/// Centrifugal matrix C(q), coefficients of v_c = [α̇², β̇², γ̇²], (3, 3) or (N, 3, 3).
#[pyfunction]
#[pyo3(signature = (q, inertia = None))]
pub fn centrifugal_matrix<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    inertia: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    matrix_of_angles(py, q, inertia, dynamics::centrifugal_matrix)
}

/// Body-rate matrix E(q) with ω = E(q)·q̇, (3, 3) or (N, 3, 3).
#[pyfunction]
pub fn body_rate_matrix<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let (qs, batched) = read_vec3_rows(q, "q")?;
    let mats: Vec<Mat3> = qs.iter().map(dynamics::body_rate_matrix).collect();
    matrices(py, &mats, batched)
}

/// Velocity term B(q)·v_b + C(q)·v_c, N·m, (3,) or (N, 3).
#[pyfunction]
#[pyo3(signature = (q, qd, inertia = None))]
pub fn velocity_term<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    inertia: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let inertia = read_inertia(inertia)?;
    let (qs, batched) = read_vec3_rows(q, "q")?;
    let qds = same_rows(qd, "qd", qs.len(), batched)?;
    let out: Vec<Vec3> =
        qs.iter().zip(&qds).map(|(q, qd)| dynamics::velocity_term(q, qd, &inertia)).collect();
    vectors(py, &out, batched)
}

/// Forward dynamics of the ideal rotor q̈ = H⁻¹(τ − B·v_b − C·v_c), rad/s², (3,) or (N, 3).
#[pyfunction]
#[pyo3(signature = (q, qd, tau, inertia = None))]
pub fn forward_dynamics<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    tau: &Bound<'py, PyAny>,
    inertia: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let inertia = read_inertia(inertia)?;
    let (qs, batched) = read_vec3_rows(q, "q")?;
    let qds = same_rows(qd, "qd", qs.len(), batched)?;
    let taus = same_rows(tau, "tau", qs.len(), batched)?;
    let out: Vec<Vec3> =
        (0..qs.len()).map(|i| dynamics::forward_dynamics(&qs[i], &qds[i], &taus[i], &inertia)).collect();
    vectors(py, &out, batched)
}

/// Kinetic energy T = ½ωᵀJω, J: a float, or (N,) for batched input.
#[pyfunction]
#[pyo3(signature = (q, qd, inertia = None))]
pub fn kinetic_energy<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    inertia: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let inertia = read_inertia(inertia)?;
    let (qs, batched) = read_vec3_rows(q, "q")?;
    let qds = same_rows(qd, "qd", qs.len(), batched)?;
    let out: Vec<f64> =
        qs.iter().zip(&qds).map(|(q, qd)| dynamics::kinetic_energy(q, qd, &inertia)).collect();
    if batched {
        Ok(PyArray1::from_vec(py, out).into_any())
    } else {
        Ok(out[0].into_pyobject(py)?.into_any())
    }
}

/// Potential energy of the unbalance m·g·d·cα·cβ, J (a float, or (N,) for batched input).
#[pyfunction]
pub fn unbalance_potential<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    unbalance_nm: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let (qs, batched) = read_vec3_rows(q, "q")?;
    let out: Vec<f64> = qs.iter().map(|q| dynamics::unbalance_potential(q, unbalance_nm)).collect();
    if batched {
        Ok(PyArray1::from_vec(py, out).into_any())
    } else {
        Ok(out[0].into_pyobject(py)?.into_any())
    }
}

/// Simulates the plant open loop under a torque sequence (`env_core::simulate`: env_core's RK4
/// integrator, zero-order hold per control period).
///
/// Parameters: the nominal plant of `config` (default preset `nominal`), or `params_json` (a
/// `PlantParams` JSON document, e.g. an episode's sampled true plant). `friction`, `saturation`,
/// `unbalance` and `actuator` (torque-gain error and current-loop lag) can be switched off.
/// `torques` (T, 3) are the commanded torques in N·m; `disturbance` an optional (T, 3) external
/// torque. Returns `(q (T+1, 3), qd (T+1, 3))` starting at (q0, qd0).
#[pyfunction]
#[pyo3(signature = (
    q0, qd0, torques, dt, substeps = 1, config = None, params_json = None, friction = true,
    saturation = true, unbalance = true, actuator = true, disturbance = None
))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    q0: &Bound<'py, PyAny>,
    qd0: &Bound<'py, PyAny>,
    torques: &Bound<'py, PyAny>,
    dt: f64,
    substeps: u32,
    config: Option<PyEnvConfig>,
    params_json: Option<&str>,
    friction: bool,
    saturation: bool,
    unbalance: bool,
    actuator: bool,
    disturbance: Option<&Bound<'py, PyAny>>,
) -> PyResult<Trajectory<'py>> {
    let options = SimulateOptions { dt_s: dt, substeps, friction, saturation, unbalance, actuator };
    // The Python argument is `dt`.
    let argument_error = |mut e: env_core::ConfigError| {
        if e.field == "dt_s" {
            e.field = "dt".into();
        }
        config_error(e)
    };
    options.validate().map_err(argument_error)?;
    let params = match (params_json, &config) {
        (Some(json), _) => {
            let p: PlantParams = serde_json::from_str(json)
                .map_err(|e| invalid_argument("params_json", e, "a valid PlantParams JSON document"))?;
            p.validate().map_err(|e| config_error(e.within("params_json")))?;
            p
        }
        (None, Some(c)) => c.inner.scenario.nominal,
        (None, None) => PlantParams::NOMINAL,
    };
    let q0 = read_vec3(q0, "q0")?;
    let qd0 = read_vec3(qd0, "qd0")?;
    let mut tau = Vec::new();
    let shape =
        read_f64(torques, &Spec { name: "torques", shape: &[None, Some(3)], labels: &["T", "3"] }, &mut tau)?;
    let steps = shape[0];
    let mut dist = Vec::new();
    let disturbance = disturbance.filter(|d| !d.is_none());
    if let Some(d) = disturbance {
        read_f64(d, &Spec { name: "disturbance", shape: &[Some(steps), Some(3)], labels: &[] }, &mut dist)?;
    }
    let dist = disturbance.map(|_| dist.as_slice());
    let sim = py
        .detach(|| env_core::simulate::simulate(&params, &q0, &qd0, &tau, dist, &options))
        .map_err(argument_error)?;
    Ok((
        PyArray1::from_vec(py, sim.q).reshape([steps + 1, 3])?,
        PyArray1::from_vec(py, sim.qd).reshape([steps + 1, 3])?,
    ))
}

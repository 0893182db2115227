//! Validation of array arguments at the boundary: dtype, shape, finiteness and range.
//!
//! Inputs may be NumPy arrays of any real dtype (float32 and float64 take a copy-free fast path;
//! integer dtypes are converted), or anything `numpy.asarray` turns into one (lists, tuples,
//! scalars). Strings, objects, booleans, complex numbers and NumPy masked arrays (whose mask
//! would be dropped) are rejected with a `TypeError`;
//! a wrong shape, a NaN/inf or an out-of-range value with a `ValueError`. Every message names the
//! argument.

use numpy::prelude::*;
use numpy::{PyArrayDyn, PyUntypedArray};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyList, PyType};

/// Formats a shape as Python does, e.g. `(8, 3)` or `(3,)`; `None` dimensions print as their label.
fn format_shape(dims: &[Option<usize>], labels: &[&str]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .enumerate()
        .map(|(i, d)| match d {
            Some(n) => n.to_string(),
            None => labels.get(i).copied().unwrap_or("any").to_string(),
        })
        .collect();
    if parts.len() == 1 {
        format!("({},)", parts[0])
    } else {
        format!("({})", parts.join(", "))
    }
}

fn format_actual(shape: &[usize]) -> String {
    let dims: Vec<Option<usize>> = shape.iter().map(|&d| Some(d)).collect();
    format_shape(&dims, &[])
}

/// The multi-index of flat position `k` in a C-ordered array of `shape`, e.g. `[2, 1]`.
pub fn unravel(shape: &[usize], mut k: usize) -> String {
    let mut idx = vec![0usize; shape.len()];
    for (slot, &d) in idx.iter_mut().zip(shape.iter()).rev() {
        if d > 0 {
            *slot = k % d;
            k /= d;
        }
    }
    let parts: Vec<String> = idx.iter().map(|i| i.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

/// What an array argument must look like.
pub struct Spec<'a> {
    /// Argument name used in messages.
    pub name: &'a str,
    /// Expected shape; `None` matches any length (printed with the matching `labels` entry).
    pub shape: &'a [Option<usize>],
    /// Labels of the free dimensions, e.g. `["T", "3"]`.
    pub labels: &'a [&'a str],
}

impl Spec<'_> {
    fn check_shape(&self, shape: &[usize]) -> PyResult<()> {
        let ok = shape.len() == self.shape.len()
            && self.shape.iter().zip(shape).all(|(e, &g)| match e {
                Some(e) => *e == g,
                None => true,
            });
        if ok {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!(
                "`{}` must have shape {}, got shape {}",
                self.name,
                format_shape(self.shape, self.labels),
                format_actual(shape)
            )))
        }
    }
}

/// Copies a float array into `out` in logical C order whatever its memory layout, returning its shape.
fn copy_typed<T: numpy::Element + Copy + Into<f64>>(
    array: &Bound<'_, PyArrayDyn<T>>,
    spec: &Spec<'_>,
    out: &mut Vec<f64>,
) -> PyResult<Vec<usize>> {
    let shape = array.shape().to_vec();
    spec.check_shape(&shape)?;
    let view = array.try_readonly().map_err(|e| PyValueError::new_err(format!("`{}`: {e}", spec.name)))?;
    out.clear();
    // `PyReadonlyArray::as_slice` also succeeds for Fortran-contiguous arrays and would hand back
    // memory order, assigning values to the wrong environments and axes. The ndarray view iterates
    // in logical (C) order for every layout: C, F, negative strides, non-contiguous slices; its
    // `as_slice` is only `Some` for standard (C) layout, which keeps the copy-free fast path.
    let logical = view.as_array();
    match logical.as_slice() {
        Some(s) => out.extend(s.iter().map(|&v| v.into())),
        None => out.extend(logical.iter().map(|&v| v.into())),
    }
    Ok(shape)
}

static MASKED_ARRAY: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// Refuses a NumPy masked array (`TypeError` naming the argument and what to pass instead): it is
/// an `ndarray` subclass whose data alone would be read, its masked values used as if valid and
/// its mask silently dropped. An exact `ndarray` (the usual argument) or a non-array costs one or
/// two type comparisons; only another `ndarray` subclass is checked against
/// `numpy.ma.MaskedArray` (imported once, on the first such argument). Nothing is copied.
pub fn refuse_masked(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
    if obj.is_exact_instance_of::<PyUntypedArray>() || !obj.is_instance_of::<PyUntypedArray>() {
        return Ok(());
    }
    let masked = MASKED_ARRAY.import(obj.py(), "numpy.ma", "MaskedArray")?;
    if obj.is_instance(masked)? {
        return Err(PyTypeError::new_err(format!(
            "`{name}` must not be a numpy masked array ({}): its mask would be ignored and the \
             masked values used; pass np.ma.filled(a, value) to choose the masked entries' values, \
             or a.data for the raw values",
            type_name(obj)
        )));
    }
    Ok(())
}

/// Reads `obj` as a real-valued array of the expected shape into `out` (as f64, C order) and
/// checks every value is finite. Returns the actual shape. A NumPy masked array is refused
/// ([`refuse_masked`]).
pub fn read_f64(obj: &Bound<'_, PyAny>, spec: &Spec<'_>, out: &mut Vec<f64>) -> PyResult<Vec<usize>> {
    refuse_masked(obj, spec.name)?;
    let shape = if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        copy_typed(a, spec, out)?
    } else if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
        copy_typed(a, spec, out)?
    } else {
        let py = obj.py();
        let array = if obj.is_instance_of::<PyUntypedArray>() {
            obj.clone()
        } else {
            let np = py.import("numpy")?;
            np.call_method1("asarray", (obj,)).map_err(|e| {
                PyValueError::new_err(format!(
                    "`{}` could not be read as a numeric array: {}",
                    spec.name,
                    e.value(py)
                ))
            })?
        };
        let untyped = array.cast::<PyUntypedArray>().map_err(|_| {
            PyTypeError::new_err(format!("`{}` must be a numeric array, got {}", spec.name, type_name(obj)))
        })?;
        let dtype = untyped.dtype();
        match dtype.kind() {
            b'f' | b'i' | b'u' => {}
            _ => {
                return Err(PyTypeError::new_err(format!(
                    "`{}` must be a real numeric array (float32 or float64), got dtype {} ({})",
                    spec.name,
                    dtype.str()?,
                    type_name(obj)
                )))
            }
        }
        let converted = array.call_method1("astype", ("float64",))?;
        let typed = converted.cast::<PyArrayDyn<f64>>()?;
        copy_typed(typed, spec, out)?
    };
    if let Some(k) = out.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "`{}` must be finite, got {} at index {}",
            spec.name,
            out[k],
            unravel(&shape, k)
        )));
    }
    Ok(shape)
}

/// Checks normalized actions lie in [−1, 1], or clips them when `clip` is set.
pub fn check_unit_range(name: &str, values: &mut [f64], shape: &[usize], clip: bool) -> PyResult<()> {
    if clip {
        values.iter_mut().for_each(|v| *v = v.clamp(-1.0, 1.0));
        return Ok(());
    }
    if let Some(k) = values.iter().position(|v| !(-1.0..=1.0).contains(v)) {
        return Err(PyValueError::new_err(format!(
            "`{name}` must lie in [-1, 1], got {} at index {}; construct the environment with \
             action_clip=True to clip out-of-range actions instead",
            values[k],
            unravel(shape, k)
        )));
    }
    Ok(())
}

/// A Python type name for messages.
pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".to_string())
}

/// Reads a 3-vector argument.
pub fn read_vec3(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<env_core::Vec3> {
    let mut buf = Vec::with_capacity(3);
    read_f64(obj, &Spec { name, shape: &[Some(3)], labels: &[] }, &mut buf)?;
    Ok(env_core::Vec3::new(buf[0], buf[1], buf[2]))
}

/// Reads either one 3-vector `(3,)` or a batch `(N, 3)`; returns the rows and whether it was batched.
pub fn read_vec3_rows(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<env_core::Vec3>, bool)> {
    let mut buf = Vec::new();
    let batched = match obj.cast::<PyUntypedArray>() {
        Ok(a) => a.ndim() == 2,
        Err(_) => obj.cast::<PyList>().is_ok_and(|l| l.get_item(0).is_ok_and(|x| x.len().is_ok())),
    };
    if batched {
        read_f64(obj, &Spec { name, shape: &[None, Some(3)], labels: &["N", "3"] }, &mut buf)?;
    } else {
        read_f64(obj, &Spec { name, shape: &[Some(3)], labels: &[] }, &mut buf)?;
    }
    let rows = buf.chunks_exact(3).map(|c| env_core::Vec3::new(c[0], c[1], c[2])).collect();
    Ok((rows, batched))
}

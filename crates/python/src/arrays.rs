//! NumPy arrays in and out: inputs checked for shape and finiteness with errors that name
//! the argument, outputs handed to NumPy without a copy.

use std::borrow::Cow;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{
    AllowTypeChange, Element, IntoPyArray, PyArrayDescrMethods, PyArrayDyn, PyArrayLikeDyn, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::value_error;

/// A float32 input: any array-like NumPy can cast to float32.
pub type Floats<'py> = PyArrayLikeDyn<'py, f32, AllowTypeChange>;
/// A float64 input.
pub type Doubles<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;
/// An integer input: any array-like of integers (or bools), as int64. Floats are refused,
/// not truncated.
pub struct Ints<'py>(PyArrayLikeDyn<'py, i64, AllowTypeChange>);

impl<'py> std::ops::Deref for Ints<'py> {
    type Target = PyArrayLikeDyn<'py, i64, AllowTypeChange>;

    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl<'a, 'py> FromPyObject<'a, 'py> for Ints<'py> {
    type Error = PyErr;

    fn extract(object: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let py = object.py();
        let array = py.import("numpy")?.getattr("asarray")?.call1((object,))?;
        let kind: String = array.getattr("dtype")?.getattr("kind")?.extract()?;
        let size: usize = array.getattr("size")?.extract()?;
        // An empty list is float64 to NumPy; it holds no value to truncate.
        if size > 0 && !matches!(kind.as_str(), "i" | "u" | "b") {
            let dtype = array.getattr("dtype")?.str()?.to_string();
            return Err(pyo3::exceptions::PyTypeError::new_err(format!("must hold integers, got dtype {dtype}")));
        }
        Ok(Ints(array.extract()?))
    }
}

/// A 0/1 input read as bytes (0 false, anything else true). A NumPy bool array is
/// viewed as uint8 in place (its bytes are not always 0 or 1, so they are never read as
/// Rust bools), where a cast would copy it (a batch's validity flags are its largest
/// array after the tracks); anything else NumPy can cast to uint8 is converted.
pub struct Bytes<'py>(PyArrayLikeDyn<'py, u8, AllowTypeChange>);

impl<'py> std::ops::Deref for Bytes<'py> {
    type Target = PyArrayLikeDyn<'py, u8, AllowTypeChange>;

    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl<'a, 'py> FromPyObject<'a, 'py> for Bytes<'py> {
    type Error = PyErr;

    fn extract(object: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let py = object.py();
        let is_bool_array =
            object.cast::<numpy::PyUntypedArray>().is_ok_and(|a| a.dtype().is_equiv_to(&numpy::dtype::<bool>(py)));
        if is_bool_array {
            let bytes = object.call_method1("view", (numpy::dtype::<u8>(py),))?;
            return Ok(Bytes(bytes.extract()?));
        }
        Ok(Bytes(object.extract()?))
    }
}

/// An input's shape and its values in row-major order: NumPy's own memory where the
/// array is C-contiguous (no copy), else a copy.
pub struct Checked<'a, T: Clone> {
    /// The shape.
    pub shape: Vec<usize>,
    /// The values, row-major.
    pub values: Cow<'a, [T]>,
}

/// `name`'s values after checking that it has `ndim` dimensions (`layout` names them in
/// the error, e.g. `[K, I, T, 2]`) and, for floats, that every value is finite.
pub fn checked<'a, T: Element + Copy + Finite>(
    name: &str,
    array: &'a PyArrayLikeDyn<'_, T, AllowTypeChange>,
    layout: &str,
) -> PyResult<Checked<'a, T>> {
    let out = values_of(name, array, layout)?;
    if let Some(at) = out.values.iter().position(|v| !v.finite()) {
        let index = unravel(at, &out.shape);
        return Err(value_error(format!("{name}{index:?}: is not a finite number")));
    }
    Ok(out)
}

/// `name`'s values after checking its number of dimensions only (any values).
pub fn values_of<'a, T: Element + Copy>(
    name: &str,
    array: &'a PyArrayLikeDyn<'_, T, AllowTypeChange>,
    layout: &str,
) -> PyResult<Checked<'a, T>> {
    let shape = array.shape().to_vec();
    let ndim = layout.split(',').count();
    if shape.len() != ndim {
        return Err(value_error(format!("{name}: has shape {shape:?}, expected {layout}")));
    }
    let values = match array.as_slice() {
        Ok(contiguous) => Cow::Borrowed(contiguous),
        Err(_) => Cow::Owned(array.as_array().iter().copied().collect()),
    };
    Ok(Checked { shape, values })
}

/// Requires that dimension `dim` of `name` (of shape `shape`) is `expected`.
pub fn require_dim(name: &str, shape: &[usize], dim: usize, expected: usize, layout: &str) -> PyResult<()> {
    if shape[dim] != expected {
        return Err(value_error(format!(
            "{name}: has shape {shape:?}, expected {layout} with {expected} at axis {dim}"
        )));
    }
    Ok(())
}

/// Requires that `name` (laid out as `layout`, e.g. `[B, M, K]`) has exactly the shape
/// `expected`.
pub fn require_shape(name: &str, layout: &str, got: &[usize], expected: &[usize]) -> PyResult<()> {
    if got != expected {
        return Err(value_error(format!("{name}: has shape {got:?}, expected {layout} = {expected:?}")));
    }
    Ok(())
}

/// A flat index as a multi-index of `shape`.
fn unravel(mut flat: usize, shape: &[usize]) -> Vec<usize> {
    let mut index = vec![0; shape.len()];
    for (d, &n) in shape.iter().enumerate().rev() {
        if n > 0 {
            index[d] = flat % n;
            flat /= n;
        }
    }
    index
}

/// Whether a value is finite (always, for integers).
pub trait Finite {
    /// True unless NaN or infinite.
    fn finite(&self) -> bool;
}

impl Finite for f32 {
    fn finite(&self) -> bool {
        self.is_finite()
    }
}

impl Finite for f64 {
    fn finite(&self) -> bool {
        self.is_finite()
    }
}

/// `values` as a NumPy array of `shape`, without copying.
pub fn to_numpy<'py, T: Element>(
    py: Python<'py>,
    shape: &[usize],
    values: Vec<T>,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let array = ArrayD::from_shape_vec(IxDyn(shape), values)
        .map_err(|e| value_error(format!("internal: an output of shape {shape:?}: {e}")))?;
    Ok(array.into_pyarray(py))
}

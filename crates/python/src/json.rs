//! JSON values between Rust and Python: results as the CLI prints them (dicts, lists,
//! numbers), and dict arguments read through serde.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString};
use serde_json::Value;

use crate::errors::value_error;

/// Any serialisable value as JSON, its numbers as the CLI prints them: an f32 becomes
/// the f64 of its shortest decimal (3.28571, not 3.285710096359253), so that a result
/// equals the CLI's JSON parsed by Python.
pub fn to_value(value: &impl serde::Serialize) -> PyResult<Value> {
    let text = serde_json::to_string(value).map_err(|e| value_error(format!("internal: {e}")))?;
    serde_json::from_str(&text).map_err(|e| value_error(format!("internal: {e}")))
}

/// One of the project's enum options by the name its configs use (`"flat"`,
/// `"summed_logits"`, ...); `what` names the argument in the error, which lists the names.
pub fn option<T: serde::de::DeserializeOwned>(what: &str, name: &str) -> PyResult<T> {
    serde_json::from_value(Value::String(name.to_string())).map_err(|e| value_error(format!("{what}: {e}")))
}

/// A JSON value as Python objects (`null` as `None`).
pub fn to_py<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => PyInt::new(py, i).into_any(),
            (None, Some(u)) => PyInt::new(py, u).into_any(),
            _ => PyFloat::new(py, n.as_f64().unwrap_or(f64::NAN)).into_any(),
        },
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(to_py(py, item)?)?;
            }
            list.into_any()
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (k, v) in map {
                dict.set_item(k, to_py(py, v)?)?;
            }
            dict.into_any()
        }
    })
}

/// Python objects (dicts, lists, numbers, strings, bools, `None`) as a JSON value;
/// `what` names the argument in errors.
pub fn from_py_json(object: &Bound<'_, PyAny>, what: &str) -> PyResult<Value> {
    if object.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(b) = object.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if object.is_instance_of::<PyInt>() {
        let i: i64 = object.extract().map_err(|_| value_error(format!("{what}: an integer beyond 64 bits")))?;
        return Ok(Value::from(i));
    }
    // NumPy's scalars: np.bool_ (not a Python bool) and integers (through `__index__`).
    if object.get_type().name()?.to_string().starts_with("bool") {
        return Ok(Value::Bool(object.is_truthy()?));
    }
    if !object.is_instance_of::<PyFloat>() && object.hasattr("__index__")? {
        if let Ok(i) = object.extract::<i64>() {
            return Ok(Value::from(i));
        }
    }
    if let Ok(f) = object.extract::<f64>() {
        return serde_json::Number::from_f64(f)
            .map(Value::Number)
            .ok_or_else(|| value_error(format!("{what}: {f} is not a finite number")));
    }
    if let Ok(s) = object.extract::<String>() {
        return Ok(Value::String(s));
    }
    if let Ok(dict) = object.cast::<PyDict>() {
        let mut map = serde_json::Map::new();
        for (k, v) in dict.iter() {
            let key: String = k.extract().map_err(|_| value_error(format!("{what}: keys must be strings")))?;
            let value = from_py_json(&v, &format!("{what}[{key:?}]"))?;
            map.insert(key, value);
        }
        return Ok(Value::Object(map));
    }
    if let Ok(list) = object.extract::<Vec<Bound<'_, PyAny>>>() {
        let items: PyResult<Vec<Value>> =
            list.iter().enumerate().map(|(i, v)| from_py_json(v, &format!("{what}[{i}]"))).collect();
        return items.map(Value::Array);
    }
    Err(value_error(format!("{what}: a {} is not a JSON value", object.get_type().name()?)))
}

//! `skyloop.load`: a schedule file with overrides, resolved once to check it
//! (every key, bound and file it names) and kept as its path and overrides,
//! which every run resolves again, as the CLI does with `--set`.

use std::path::PathBuf;

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use skyloop_schedule::{Override, Schedule as Checked};

use crate::errors::{detached, ScheduleError};

/// A checked schedule: its file and the overrides of its keys.
#[pyclass(module = "skyloop._skyloop", frozen)]
pub struct Schedule {
    pub(crate) path: PathBuf,
    pub(crate) overrides: Vec<Override>,
    name: String,
    cycles: u64,
    text: String,
}

#[pymethods]
impl Schedule {
    /// The schedule file.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Its `name` key.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// The plant cycles a run of it steps (1 kHz).
    #[getter]
    fn cycles(&self) -> u64 {
        self.cycles
    }

    /// The overrides, as `(key, TOML text of the value)` pairs.
    #[getter]
    fn overrides(&self) -> Vec<(String, String)> {
        self.overrides
            .iter()
            .map(|o| (o.key.clone(), o.value.to_string()))
            .collect()
    }

    /// The resolved document: every path absolute, every override in place,
    /// as the nodes of a run load it.
    #[getter]
    fn text(&self) -> &str {
        &self.text
    }

    fn __repr__(&self) -> String {
        format!(
            "Schedule({:?}, {} overrides)",
            self.path.display().to_string(),
            self.overrides.len()
        )
    }
}

/// Loads and checks the schedule at `path` with the overrides in `set`
/// (`{"road.seed": 3}`, the CLI's `--set road.seed=3`).
#[pyfunction]
#[pyo3(signature = (path, set = None))]
pub fn load(py: Python<'_>, path: PathBuf, set: Option<&Bound<'_, PyDict>>) -> PyResult<Schedule> {
    let mut overrides = Vec::new();
    for (k, v) in set.into_iter().flat_map(|d| d.iter()) {
        let key: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err("set: the keys are dotted names, as strings"))?;
        // The CLI's own check of a key: dotted words.
        let checked: Override = format!("{key}=0").parse().map_err(ScheduleError::new_err)?;
        overrides.push(Override {
            key: checked.key,
            value: to_toml(&key, &v)?,
        });
    }
    detached(py, || {
        let resolved = Checked::resolve(&path, &overrides, None)
            .map_err(|e| ScheduleError::new_err(e.to_string()))?;
        Ok(Schedule {
            name: resolved.schedule.name.clone(),
            cycles: resolved.schedule.cycles(),
            text: resolved.text().to_string(),
            path,
            overrides,
        })
    })
}

/// A Python value as the TOML value of key `key`.
fn to_toml(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    use toml::Value;
    if v.is_instance_of::<PyBool>() {
        return Ok(Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(Value::Integer(v.extract().map_err(|_| {
            ScheduleError::new_err(format!("set: key `{key}`: {v} does not fit 64 bits"))
        })?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Value::String(v.extract()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: PyResult<Vec<Value>> = v.try_iter()?.map(|x| to_toml(key, &x?)).collect();
        return Ok(Value::Array(items?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let name: String = k.extract()?;
            let value = to_toml(&format!("{key}.{name}"), &x)?;
            t.insert(name, value);
        }
        return Ok(Value::Table(t));
    }
    Err(ScheduleError::new_err(format!(
        "set: key `{key}`: a {} is no TOML value (give a bool, int, float, str, list or dict)",
        v.get_type().name()?
    )))
}

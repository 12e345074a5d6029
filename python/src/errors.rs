//! The package's exceptions, and the one way Rust work runs for Python:
//! without the GIL, its panics caught and raised as exceptions.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use skyloop_runtime::error::RunError as Failure;

pyo3::create_exception!(
    _skyloop,
    ScheduleError,
    PyValueError,
    "A schedule, suite or parameter file refused: the message names file:line and key, as the CLI's does."
);
pyo3::create_exception!(
    _skyloop,
    RunError,
    PyRuntimeError,
    "A run that could not start or did not end well: a node failed, a folder could not be written."
);

/// An error as the CLI prints it (after `skyloop: error: `): its text, with
/// each cause the text does not already say.
pub fn text(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let c_text = c.to_string();
        if !text.contains(&c_text) {
            text = format!("{text}: {c_text}");
        }
        cause = c.source();
    }
    text
}

/// A runtime failure as its exception: a refused file is a [`ScheduleError`].
pub fn raise(e: &Failure) -> PyErr {
    match e {
        Failure::Param(p) => ScheduleError::new_err(p.to_string()),
        other => RunError::new_err(text(other)),
    }
}

/// Runs `work` with the GIL released; a panic in it becomes a [`RunError`]
/// instead of crossing into the interpreter.
pub fn detached<T: Send>(py: Python<'_>, work: impl FnOnce() -> PyResult<T> + Send) -> PyResult<T> {
    py.detach(|| {
        catch_unwind(AssertUnwindSafe(work)).unwrap_or_else(|p| {
            let what = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Err(RunError::new_err(format!("skyloop failed inside: {what}")))
        })
    })
}

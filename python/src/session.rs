//! `skyloop.Session` in simulate mode: the one-process closed loop of
//! `skyloop.simulate` held in this object and stepped by the script
//! ([`Stepper`]), a cycle or many per call. Reading a value, setting a
//! tunable and capturing cycles cost no JSON and no allocation per step: a
//! name is looked up once into an index of the A2L's measurements
//! (`skyloop_io::xcp::map::signals`), read straight from the last cycle's
//! record, and a capture appends to columns it owns.
//!
//! A `pyclass` cannot borrow, and the stepper borrows its schedule: the
//! session owns the resolved schedule through a raw pointer and frees it
//! after the stepper is gone (`Drop`), so that a script that opens thousands
//! of sessions (a sweep) keeps none of their schedules.
//!
//! Stepping holds the GIL: the loop's controller task (an FMU's library
//! among them) stays on the thread that made it, and a step of one cycle is
//! shorter than releasing and taking the GIL back.

use std::collections::HashMap;
use std::path::PathBuf;

use pyo3::exceptions::{PyKeyError, PyValueError};
use pyo3::prelude::*;
use skyloop_controller::tune;
use skyloop_io::xcp::map::{signals, Signal};
use skyloop_runtime::closed_loop::stepper::{Stepper, StepperChange, TuneRefused};
use skyloop_runtime::closed_loop::SimSummary;
use skyloop_schedule::Schedule as Checked;

pub(crate) use skyloop_core::params::closest;

use crate::errors::{raise, RunError, ScheduleError};
use crate::schedule::Schedule;

/// Cycles a step runs between two looks for a signal (Ctrl-C): 10 s of the
/// plant's time, some tenths of a second of the wall clock.
const SIGNAL_STRIDE: u64 = 10_000;

/// The columns one `capture` fills as the session steps.
pub(crate) struct Capture {
    pub(crate) signals: Vec<usize>,
    pub(crate) cycles: Vec<u64>,
    pub(crate) columns: Vec<Vec<f64>>,
}

/// A `KeyError` naming `name` and the measurements and tunables closest to it.
pub(crate) fn unknown_name(signals: &[Signal], name: &str) -> PyErr {
    let all = signals
        .iter()
        .map(|s| s.name.as_str())
        .chain(tune::TABLE.iter().map(|t| t.name));
    let close = closest(name, all);
    let hint = if close.is_empty() {
        "see Session.names()".to_string()
    } else {
        format!("did you mean {}?", close.join(", "))
    };
    PyKeyError::new_err(format!(
        "no measurement or tunable `{name}` in this run's A2L: {hint}"
    ))
}

/// Every name a session's `get` reads: the A2L's measurements, then the tunables.
pub(crate) fn all_names(signals: &[Signal]) -> Vec<String> {
    signals
        .iter()
        .map(|s| s.name.clone())
        .chain(tune::TABLE.iter().map(|t| t.name.to_string()))
        .collect()
}

/// A capture of the measurements `names`, with room for the `left` cycles of the run.
pub(crate) fn new_capture(
    names: &[String],
    signals: &[Signal],
    by_name: &HashMap<String, usize>,
    left: u64,
) -> PyResult<Capture> {
    let mut indices = Vec::with_capacity(names.len());
    for n in names {
        match by_name.get(n) {
            Some(&i) => indices.push(i),
            None if tune::index(n).is_some() => {
                return Err(PyValueError::new_err(format!(
                    "{n} is a tunable: capture takes measurements; get reads a tunable"
                )))
            }
            None => return Err(unknown_name(signals, n)),
        }
    }
    // Room for the cycles left, up to a million (8 MB a name) at first:
    // a capture of every name over an hour's schedule grows as it goes.
    let room = (left as usize).min(1 << 20);
    Ok(Capture {
        cycles: Vec::with_capacity(room),
        columns: indices.iter().map(|_| Vec::with_capacity(room)).collect(),
        signals: indices,
    })
}

/// What capture `id` of `captures` holds: the cycles and, by name, each one's values.
pub(crate) fn captured(
    captures: &[Capture],
    id: usize,
    signals: &[Signal],
) -> PyResult<(Vec<u64>, Columns)> {
    let c = captures
        .get(id)
        .ok_or_else(|| RunError::new_err(format!("no capture {id}")))?;
    let columns = c
        .signals
        .iter()
        .zip(&c.columns)
        .map(|(&i, v)| (signals[i].name.clone(), v.clone()))
        .collect();
    Ok((c.cycles.clone(), columns))
}

/// Captured columns by name, in the order asked for.
pub(crate) type Columns = Vec<(String, Vec<f64>)>;

/// A simulate-mode session: the loop, and what the script asked of it.
#[pyclass(module = "skyloop._skyloop", unsendable)]
pub struct SimSession {
    /// Owned: made by `Box::into_raw`, freed in `Drop` after `stepper`.
    owned: std::ptr::NonNull<Checked>,
    /// `*owned`, for as long as the session lives (never handed out).
    schedule: &'static Checked,
    /// Borrows `schedule`; dropped before it is freed.
    stepper: Option<Stepper<'static>>,
    signals: Vec<Signal>,
    by_name: HashMap<String, usize>,
    captures: Vec<Capture>,
    /// The changes made, once the session is closed.
    changed: Vec<StepperChange>,
}

impl SimSession {
    fn open(&mut self) -> PyResult<&mut Stepper<'static>> {
        self.stepper.as_mut().ok_or_else(|| {
            RunError::new_err("the session is closed: nothing more can be stepped, read or set")
        })
    }

    /// A `KeyError` naming `name` and the names closest to it.
    fn unknown(&self, name: &str) -> PyErr {
        unknown_name(&self.signals, name)
    }
}

#[pymethods]
impl SimSession {
    /// The loop of `schedule`, before its first cycle.
    #[new]
    fn new(schedule: &Schedule) -> PyResult<Self> {
        let resolved = Checked::resolve(&schedule.path, &schedule.overrides, None)
            .map_err(|e| ScheduleError::new_err(e.to_string()))?;
        let owned = std::ptr::NonNull::from(Box::leak(Box::new(resolved.schedule)));
        // SAFETY: `owned` stays allocated until `Drop` frees it, after the
        // stepper that borrows it is dropped; nothing else keeps the reference.
        let schedule: &'static Checked = unsafe { owned.as_ref() };
        let stepper = match Stepper::of(schedule) {
            Ok(s) => s,
            Err(e) => {
                // SAFETY: made above by `Box::leak`, and nothing borrows it any more.
                drop(unsafe { Box::from_raw(owned.as_ptr()) });
                return Err(raise(&e));
            }
        };
        let signals = signals();
        let by_name = signals
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.clone(), i))
            .collect();
        Ok(SimSession {
            owned,
            schedule,
            stepper: Some(stepper),
            signals,
            by_name,
            captures: Vec::new(),
            changed: Vec::new(),
        })
    }

    /// Runs `n` cycles; gives the cycle reached. Refuses, stepping none,
    /// more cycles than remain; raises where the loop stops on its own (a
    /// non-finite state, a failed FMU), the cycles before the stop run.
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<u64> {
        let Self {
            stepper,
            signals,
            captures,
            schedule,
            ..
        } = self;
        let stepper = stepper.as_mut().ok_or_else(|| {
            RunError::new_err("the session is closed: nothing more can be stepped, read or set")
        })?;
        let stopped = |s: &Stepper<'_>| {
            s.stopped().map(|why| {
                RunError::new_err(format!("the loop stopped at cycle {}: {why}", s.cycle()))
            })
        };
        if let Some(e) = stopped(stepper) {
            return Err(e);
        }
        let left = schedule.cycles() - stepper.cycle();
        if n > left {
            return Err(RunError::new_err(format!(
                "step({n}): only {left} of the schedule's {} cycles are left (at cycle {}); nothing was stepped",
                schedule.cycles(),
                stepper.cycle()
            )));
        }
        let mut left = n;
        while left > 0 {
            // A long step looks for Ctrl-C between strides: the GIL is held, so
            // Python's own handler cannot run until the call returns.
            let stride = left.min(SIGNAL_STRIDE);
            if captures.is_empty() {
                stepper.step(stride);
            } else {
                stepper.step_with(stride, |r| {
                    for c in captures.iter_mut() {
                        c.cycles.push(r.state.cycle);
                        for (column, &i) in c.columns.iter_mut().zip(&c.signals) {
                            column.push(signals[i].value(r));
                        }
                    }
                });
            }
            left -= stride;
            if left > 0 && stepper.stopped().is_none() {
                py.check_signals()?;
            }
        }
        if stepper.stopped_by_signal() {
            // A Ctrl-C stops this session (its error says so), not the next run.
            skyloop_runtime::rt::clear_stop_request();
        }
        match stopped(stepper) {
            Some(e) => Err(e),
            None => Ok(stepper.cycle()),
        }
    }

    /// Cycles run so far.
    #[getter]
    fn cycle(&self) -> u64 {
        self.stepper.as_ref().map_or(0, Stepper::cycle)
    }

    /// Cycles the schedule plans.
    #[getter]
    fn planned(&self) -> u64 {
        self.schedule.cycles()
    }

    /// Why the loop stopped before its planned end, if it did.
    #[getter]
    fn stopped(&self) -> Option<String> {
        self.stepper.as_ref().and_then(Stepper::stopped)
    }

    /// Measurement `name`'s value in the last cycle stepped, or tunable
    /// `name`'s value as the controller holds it.
    fn get(&mut self, name: &str) -> PyResult<f64> {
        if let Some(&i) = self.by_name.get(name) {
            let stepper = self.open()?;
            if stepper.cycle() == 0 {
                return Err(RunError::new_err(format!(
                    "{name}: no cycle stepped yet; get reads the last cycle stepped"
                )));
            }
            let r = stepper.last();
            return Ok(self.signals[i].value(&r));
        }
        if let Some(v) = self.open()?.tunable(name) {
            return Ok(v);
        }
        Err(self.unknown(name))
    }

    /// Sets tunable `name` to `value` from the next cycle's frame on.
    fn set(&mut self, name: &str, value: f64) -> PyResult<()> {
        if self.by_name.contains_key(name) {
            return Err(PyValueError::new_err(format!(
                "{name} is a measurement of the plant: only tunables can be set"
            )));
        }
        let law = self.schedule.controller.name();
        match self.open()?.tune(name, value) {
            Ok(()) => Ok(()),
            Err(TuneRefused::Unknown) => Err(self.unknown(name)),
            Err(TuneRefused::NotInLaw(_)) => Err(PyValueError::new_err(format!(
                "{name}: the run's law ({law}) has no such parameter to set"
            ))),
            Err(TuneRefused::OutOfRange { min, max }) => Err(PyValueError::new_err(format!(
                "{name} = {value} refused: it must be finite and within {min} to {max}{}",
                if tune::index(name)
                    .is_some_and(|i| tune::TABLE[i].kind == tune::TunableKind::Switch)
                {
                    ", 0 or 1 (a switch)"
                } else {
                    ""
                }
            ))),
        }
    }

    /// Starts capturing `names` at every cycle stepped from now on; gives the capture's number.
    fn capture(&mut self, names: Vec<String>) -> PyResult<usize> {
        self.open()?;
        let left = self.schedule.cycles().saturating_sub(self.cycle());
        let c = new_capture(&names, &self.signals, &self.by_name, left)?;
        self.captures.push(c);
        Ok(self.captures.len() - 1)
    }

    /// What capture `id` holds: the cycles and, by name, each one's values.
    fn captured(&self, id: usize) -> PyResult<(Vec<u64>, Columns)> {
        captured(&self.captures, id, &self.signals)
    }

    /// Every name `get` reads: the A2L's measurements, then the tunables.
    fn names(&self) -> Vec<String> {
        all_names(&self.signals)
    }

    /// Every change of a tunable made, as JSON: `[{cycle, parameter, old, new}]`.
    fn changes(&self) -> PyResult<String> {
        let changes = self
            .stepper
            .as_ref()
            .map_or(&self.changed[..], Stepper::changes);
        serde_json::to_string(changes).map_err(|e| RunError::new_err(e.to_string()))
    }

    /// Ends the loop where it is: its summary as `skyloop.simulate` gives
    /// it, with the changes made (`calibrations`); with `out`, writes
    /// `summary.json` and `trace.csv` there.
    #[pyo3(signature = (out = None))]
    fn close(&mut self, out: Option<PathBuf>) -> PyResult<String> {
        let stepper = self
            .stepper
            .take()
            .ok_or_else(|| RunError::new_err("the session is closed already"))?;
        self.changed = stepper.changes().to_vec();
        let changes = &self.changed;
        let trace = stepper.finish_trace();
        let s = self.schedule;
        let summary = SimSummary::of(s, s.controller, &trace);
        let mut json =
            serde_json::to_value(&summary).map_err(|e| RunError::new_err(e.to_string()))?;
        json["calibrations"] =
            serde_json::to_value(changes).map_err(|e| RunError::new_err(e.to_string()))?;
        if let Some(dir) = &out {
            skyloop_suite::write_json(&dir.join("summary.json"), &json).map_err(|e| raise(&e))?;
            trace
                .save_csv(&dir.join("trace.csv"))
                .map_err(RunError::new_err)?;
        }
        Ok(json.to_string())
    }
}

impl Drop for SimSession {
    fn drop(&mut self) {
        // The stepper first: it borrows the schedule freed next.
        self.stepper = None;
        // SAFETY: `owned` came from `Box::leak` in `new`, is freed only here,
        // and no borrow of it is left.
        drop(unsafe { Box::from_raw(self.owned.as_ptr()) });
    }
}

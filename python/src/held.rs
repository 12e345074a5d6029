//! `skyloop.Session` in lockstep mode: a two-process lockstep run, the plant
//! node and the controller node as `skyloop run --mode lockstep` starts
//! them, with this script as its clock. The supervisor runs in a thread of
//! its own (`supervisor::run` with [`RunRequest::held`]); the session opens
//! the run's services under the run id it gave it and
//!
//! - grants cycles to the plant node (`session_grant`), which runs each one
//!   only once granted (`skyloop_runtime::node::held`);
//! - reads each cycle's measurements the plant publishes after it
//!   (`session_values`), the latest for `get`, every one for a `capture`;
//! - sets a tunable by sending the controller the whole calibration set on
//!   the run's `calibration` service, the message the XCP slave sends: the
//!   controller applies it at its next activation, before the frame, and
//!   keeps it (task cycle, frame, old, new) in `controller.json`, so the
//!   summary has it and `skyloop replay` applies it at the same activation.
//!
//! A change is sent before the grant of the cycle it is for, and the plant
//! sends no frame before that grant: the controller always has it before the
//! frame, and where it lands depends on no timing. The values service keeps
//! the newest 8 samples (`skyloop_io::shm`): while a capture runs, the
//! session grants at most that many cycles at a time, so that none is lost.

use std::path::PathBuf;
use std::thread::JoinHandle;

use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use skyloop_controller::tune;
use skyloop_io::messages::{CalibrationMsg, GrantMsg, SessionValuesMsg, MAX_SIGNALS};
use skyloop_io::shm::{send, topic, Link, Pub, Sub};
use skyloop_io::xcp::map::{signals, Signal};
use skyloop_runtime::supervisor::{self, RunRequest};
use skyloop_schedule::{ControllerKind, Override, Schedule as Checked};

use crate::errors::{text, RunError, ScheduleError};
use crate::schedule::Schedule;
use crate::session::{all_names, captured, new_capture, unknown_name, Capture, Columns};

/// Cycles granted at a time while a capture runs: the values service's buffer.
const CAPTURE_STRIDE: u64 = 8;

/// How long the session waits for the plant's first word before it looks
/// whether the run ended (ns); the wait goes on while the run does.
const LOOK_NS: u64 = 50_000_000;

/// Polls of a wait spun before it sleeps.
const SPIN_POLLS: u32 = 2048;

/// A change `set` made: the cycle before which it was sent.
#[derive(serde::Serialize)]
struct Change {
    cycle: u64,
    parameter: String,
    old: f64,
    new: f64,
}

type Ran = Result<(String, PathBuf), String>;

/// The session's ends of the run's services.
struct Ports {
    grant: Pub<GrantMsg>,
    values: Sub<SessionValuesMsg>,
    calibration: Pub<CalibrationMsg>,
    /// Holds the iceoryx2 node; dropped last.
    _link: Link,
}

/// A lockstep session: the run, and what the script asked of it.
#[pyclass(module = "skyloop._skyloop", unsendable)]
pub struct HeldSession {
    schedule: Checked,
    ports: Option<Ports>,
    supervisor: Option<JoinHandle<Ran>>,
    signals: Vec<Signal>,
    by_name: std::collections::HashMap<String, usize>,
    /// Whether the plant said it waits for its first grant.
    ready: bool,
    stepped: u64,
    last: Box<SessionValuesMsg>,
    values: [f64; tune::TUNABLES],
    seq: u32,
    changes: Vec<Change>,
    captures: Vec<Capture>,
    /// The run's summary and folder once closed.
    ended: Option<(String, PathBuf)>,
    /// Why the run failed, once it did: said again by every later close.
    failed: Option<String>,
    run_id: String,
}

impl HeldSession {
    fn ports(&self) -> PyResult<&Ports> {
        self.ports.as_ref().ok_or_else(|| {
            RunError::new_err("the session is closed: nothing more can be stepped, read or set")
        })
    }

    /// Whether the run ended, and then how: the session raises what it says.
    fn ended_early(&mut self) -> Option<PyErr> {
        if !self
            .supervisor
            .as_ref()
            .is_some_and(JoinHandle::is_finished)
        {
            return None;
        }
        let ran = self.join();
        self.end();
        match ran {
            Ok(ended) => {
                // Stopped by Ctrl-C, or on its own (a non-finite state, a failed
                // FMU): its summary says why, and close gives it.
                let interrupted = serde_json::from_str::<serde_json::Value>(&ended.0)
                    .is_ok_and(|v| v["interrupted"] == true);
                self.ended = Some(ended);
                if interrupted {
                    return Some(PyKeyboardInterrupt::new_err(format!(
                        "the session's run was stopped by a signal at cycle {}",
                        self.stepped
                    )));
                }
                Some(RunError::new_err(format!(
                    "the lockstep run ended at cycle {} of {} before the session stepped it: see its summary.json",
                    self.stepped,
                    self.schedule.cycles()
                )))
            }
            Err(e) => {
                let why = format!("the lockstep run failed: {e}");
                self.failed = Some(why.clone());
                Some(RunError::new_err(why))
            }
        }
    }

    fn join(&mut self) -> Ran {
        match self.supervisor.take().map(JoinHandle::join) {
            Some(Ok(ran)) => ran,
            Some(Err(_)) => Err("the supervisor's thread panicked".into()),
            None => Err("the session's run was joined already".into()),
        }
    }

    /// Takes every sample that came; whether the plant has run `until` cycles.
    fn take(&mut self, until: u64) -> bool {
        let Some(ports) = self.ports.as_ref() else {
            return false;
        };
        while let Ok(Some(sample)) = ports.values.receive() {
            let m = &*sample;
            if m.stepped == 0 {
                self.ready = true;
                continue;
            }
            if m.stepped <= self.stepped {
                continue;
            }
            self.ready = true;
            self.stepped = m.stepped;
            *self.last = *m;
            for c in self.captures.iter_mut() {
                c.cycles.push(m.stepped - 1);
                for (column, &i) in c.columns.iter_mut().zip(&c.signals) {
                    column.push(if i < m.count as usize {
                        m.values[i]
                    } else {
                        f64::NAN
                    });
                }
            }
        }
        self.stepped >= until
    }

    /// Waits until `done()` holds of what came, raising where the run
    /// ended first or Ctrl-C came.
    fn wait(&mut self, py: Python<'_>, done: impl Fn(&Self) -> bool, until: u64) -> PyResult<()> {
        let mut polls = 0u32;
        let mut next_look = skyloop_runtime::rt::now_ns() + LOOK_NS;
        loop {
            self.take(until);
            if done(self) {
                return Ok(());
            }
            if let Some(e) = self.ended_early() {
                return Err(e);
            }
            if skyloop_runtime::rt::stop_requested() {
                return Err(PyKeyboardInterrupt::new_err(
                    "the session's run was stopped by a signal",
                ));
            }
            let now = skyloop_runtime::rt::now_ns();
            if now >= next_look {
                next_look = now + LOOK_NS;
                py.check_signals()?;
            }
            polls = polls.saturating_add(1);
            if polls < SPIN_POLLS {
                std::hint::spin_loop();
            } else if polls < 2 * SPIN_POLLS {
                std::thread::yield_now();
            } else {
                std::thread::sleep(std::time::Duration::from_micros(20));
            }
        }
    }

    /// Waits for the plant's word that both nodes are up, before any grant or change.
    fn wait_ready(&mut self, py: Python<'_>) -> PyResult<()> {
        if !self.ready {
            self.wait(py, |s| s.ready, 0)?;
        }
        Ok(())
    }

    /// Lets the plant run to its end unheld: once it has said it waits (a
    /// grant before would be lost), or not at all where the run ended first.
    /// Bounded: the supervisor ends a run whose nodes do not start.
    fn release(&mut self) {
        while !self.ready && !self.supervisor.as_ref().is_none_or(JoinHandle::is_finished) {
            self.take(0);
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        if self.ready {
            let _ = self.grant(u64::MAX);
        }
    }

    /// Drops the session's ports once the run has ended, and removes what
    /// a node that was killed left in shared memory, as the next run's start
    /// would (`Link::open`).
    fn end(&mut self) {
        self.ports = None;
        let _ = Link::open(&self.run_id, "skyloop-session-end");
    }

    fn grant(&self, cycles: u64) -> PyResult<()> {
        send(&self.ports()?.grant, GrantMsg { cycles })
            .map_err(|e| RunError::new_err(format!("session: cannot grant: {e}")))
    }

    fn unknown(&self, name: &str) -> PyErr {
        unknown_name(&self.signals, name)
    }
}

#[pymethods]
impl HeldSession {
    /// Starts the run of `schedule` in lockstep, held: the nodes come up and
    /// the plant waits for the first grant. `out`: the run folder.
    #[new]
    #[pyo3(signature = (schedule, out = None))]
    fn new(schedule: &Schedule, out: Option<PathBuf>) -> PyResult<Self> {
        let mut overrides = schedule.overrides.clone();
        overrides.push(Override {
            key: "run.mode".into(),
            value: toml::Value::String("lockstep".into()),
        });
        let resolved = Checked::resolve(&schedule.path, &overrides, None)
            .map_err(|e| ScheduleError::new_err(e.to_string()))?;
        let s = resolved.schedule;
        if s.run.transport != skyloop_schedule::Transport::Shm
            || s.controller == ControllerKind::External
        {
            return Err(RunError::new_err(format!(
                "{}: a lockstep session holds a run on shared memory with a law skyloop runs \
                 (run.transport = \"shm\"; not law = \"external\")",
                s.path.display()
            )));
        }
        if s.xcp.is_some() {
            // Two sources of calibrations would each undo the other's changes.
            return Err(RunError::new_err(format!(
                "{}: a lockstep session sets the tunables itself; a schedule with an XCP slave ([xcp]) cannot be held by one",
                s.path.display()
            )));
        }
        let run_id = supervisor::new_run_id();
        let run_id_kept = run_id.clone();
        let err = |e: skyloop_io::shm::ShmError| RunError::new_err(e.to_string());
        let link = Link::open(&run_id, "skyloop-session").map_err(err)?;
        let ports = Ports {
            grant: link.publisher(topic::SESSION_GRANT).map_err(err)?,
            values: link.subscriber(topic::SESSION_VALUES).map_err(err)?,
            calibration: link.publisher(topic::CALIBRATION).map_err(err)?,
            _link: link,
        };
        let req = RunRequest {
            schedule: schedule.path.clone(),
            overrides,
            run: None,
            out,
            live: false,
            held: Some(run_id),
        };
        let supervisor = std::thread::Builder::new()
            .name("skyloop-session".into())
            .spawn(move || -> Ran {
                let ran = supervisor::run(&req);
                // A Ctrl-C stopped this run (its summary says so), not the next one.
                skyloop_runtime::rt::clear_stop_request();
                match ran {
                    Ok((summary, dir)) => serde_json::to_string(&summary)
                        .map(|j| (j, dir))
                        .map_err(|e| e.to_string()),
                    Err(e) => Err(text(&e)),
                }
            })
            .map_err(|e| RunError::new_err(format!("cannot start the session's run: {e}")))?;
        let signals: Vec<Signal> = signals().into_iter().take(MAX_SIGNALS).collect();
        let by_name = signals
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.clone(), i))
            .collect();
        Ok(HeldSession {
            values: tune::values(&s.controller_params),
            schedule: s,
            ports: Some(ports),
            supervisor: Some(supervisor),
            signals,
            by_name,
            ready: false,
            stepped: 0,
            last: Box::new(SessionValuesMsg {
                stepped: 0,
                count: 0,
                reserved: 0,
                values: [f64::NAN; MAX_SIGNALS],
            }),
            seq: 0,
            changes: Vec::new(),
            captures: Vec::new(),
            ended: None,
            failed: None,
            run_id: run_id_kept,
        })
    }

    /// Grants `n` cycles and waits until the plant has run them; gives the
    /// cycle reached. Refuses, stepping none, more than remain.
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<u64> {
        self.ports()?;
        let planned = self.schedule.cycles();
        let left = planned - self.stepped;
        if n > left {
            return Err(RunError::new_err(format!(
                "step({n}): only {left} of the schedule's {planned} cycles are left (at cycle {}); nothing was stepped",
                self.stepped
            )));
        }
        self.wait_ready(py)?;
        let target = self.stepped + n;
        while self.stepped < target {
            let to = if self.captures.is_empty() {
                target
            } else {
                target.min(self.stepped + CAPTURE_STRIDE)
            };
            self.grant(to)?;
            self.wait(py, |s| s.stepped >= to, to)?;
        }
        Ok(self.stepped)
    }

    /// Cycles run so far.
    #[getter]
    fn cycle(&self) -> u64 {
        self.stepped
    }

    /// Cycles the schedule plans.
    #[getter]
    fn planned(&self) -> u64 {
        self.schedule.cycles()
    }

    /// Measurement `name` in the last cycle stepped, or tunable `name` as set.
    fn get(&mut self, name: &str) -> PyResult<f64> {
        self.ports()?;
        if let Some(&i) = self.by_name.get(name) {
            if self.stepped == 0 {
                return Err(RunError::new_err(format!(
                    "{name}: no cycle stepped yet; get reads the last cycle stepped"
                )));
            }
            return Ok(if i < self.last.count as usize {
                self.last.values[i]
            } else {
                f64::NAN
            });
        }
        match tune::index(name) {
            // A stimulus's value where its window held the last frame, as the one-process session says.
            Some(i) => Ok(self
                .stepped
                .checked_sub(1)
                .and_then(|k| {
                    skyloop_runtime::calibrate::stimulus::driven_value(&self.schedule, i, k)
                })
                .unwrap_or(self.values[i])),
            None => Err(self.unknown(name)),
        }
    }

    /// Sets tunable `name` to `value` from the next cycle's frame on: the
    /// calibration goes to the controller before that cycle is granted.
    fn set(&mut self, py: Python<'_>, name: &str, value: f64) -> PyResult<()> {
        self.ports()?;
        if self.by_name.contains_key(name) {
            return Err(PyValueError::new_err(format!(
                "{name} is a measurement of the plant: only tunables can be set"
            )));
        }
        let Some(i) = tune::index(name) else {
            return Err(self.unknown(name));
        };
        let s = &self.schedule;
        if s.controller == ControllerKind::Passive || !skyloop_runtime::calibrate::writable(s, i) {
            return Err(PyValueError::new_err(format!(
                "{name}: the run's law ({}) has no such parameter to set",
                s.controller.name()
            )));
        }
        if let Err(e) = tune::check(i, value, s.calibration.damper.current_max_a) {
            let switch = tune::TABLE[i].kind == tune::TunableKind::Switch;
            return Err(PyValueError::new_err(format!(
                "{name} = {value} refused: it must be finite and within {} to {}{}",
                e.min,
                e.max,
                if switch { ", 0 or 1 (a switch)" } else { "" }
            )));
        }
        let old = self.values[i];
        if old.to_bits() == value.to_bits() {
            return Ok(());
        }
        self.wait_ready(py)?;
        self.values[i] = value;
        // Above any number a schedule's XCP slave gives its own changes.
        self.seq = self.seq.max(SESSION_SEQ) + 1;
        let msg = skyloop_runtime::calibrate::message(self.seq, &self.values);
        send(&self.ports()?.calibration, msg)
            .map_err(|e| RunError::new_err(format!("session: cannot send {name}: {e}")))?;
        self.changes.push(Change {
            cycle: self.stepped,
            parameter: name.into(),
            old,
            new: value,
        });
        Ok(())
    }

    /// Starts capturing `names` at every cycle stepped from now on; gives its number.
    fn capture(&mut self, names: Vec<String>) -> PyResult<usize> {
        self.ports()?;
        let left = self.schedule.cycles().saturating_sub(self.stepped);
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

    /// Every change `set` made, as JSON: `[{cycle, parameter, old, new}]`.
    fn changes(&self) -> PyResult<String> {
        serde_json::to_string(&self.changes).map_err(|e| RunError::new_err(e.to_string()))
    }

    /// Ends the session: the plant runs the cycles not stepped (a lockstep
    /// run folder covers its schedule), the nodes end, and the supervisor
    /// writes the summary. Gives the summary and the run folder.
    fn close(&mut self, py: Python<'_>) -> PyResult<(String, PathBuf)> {
        if let Some(e) = &self.ended {
            return Ok(e.clone());
        }
        if let Some(why) = &self.failed {
            return Err(RunError::new_err(why.clone()));
        }
        self.release();
        let handle = self.supervisor.take();
        let ran = py.detach(|| match handle.map(JoinHandle::join) {
            Some(Ok(ran)) => ran,
            Some(Err(_)) => Err("the supervisor's thread panicked".into()),
            None => Err("the session's run ended before it was closed".into()),
        });
        self.end();
        let ended = ran.map_err(|e| {
            let why = format!("the lockstep run failed: {e}");
            self.failed = Some(why.clone());
            RunError::new_err(why)
        })?;
        self.ended = Some(ended.clone());
        Ok(ended)
    }
}

/// The first number of a session's changes: far above any a schedule's XCP
/// slave gives its own in one run.
const SESSION_SEQ: u32 = 1 << 24;

impl Drop for HeldSession {
    fn drop(&mut self) {
        // A session dropped unclosed lets its run go to its end, and waits
        // for it, so that no node outlives it.
        if self.supervisor.is_some() {
            self.release();
            if let Some(h) = self.supervisor.take() {
                let _ = h.join();
            }
            self.end();
        }
    }
}

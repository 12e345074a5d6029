//! Calibration while a run goes: the controller's tunables as the XCP slave
//! serves them, and the controller's side of a change.
//!
//! The slave (in the plant process) sends the whole set of values with the
//! number of its last change over iceoryx2 (`CalibrationMsg`). The
//! controller looks for a new set at the start of each activation, before it
//! processes the frame: a change so takes effect at the next controller
//! period boundary, never within one. Each command says which change it was
//! computed with, so the plant's recording can name the first command of each
//! change, and the controller keeps every change it applied (task cycle,
//! frame, parameter, old, new) for the summary and for `skyloop replay`,
//! which applies each at the same activation.

pub mod a2l;
pub mod residual;
pub mod stimulus;

use serde::{Deserialize, Serialize};
use skyloop_controller::tune::{self, TunableKind, TUNABLES};
use skyloop_io::messages::CalibrationMsg;
use skyloop_io::shm::{self, Sub};
use skyloop_io::xcp::map::Param;

use skyloop_schedule::{ControllerKind, Schedule};

/// The iceoryx2 service calibrations travel on.
pub const SERVICE: &str = "calibration";

/// Changes a controller keeps; one more is counted, not kept.
const KEPT: usize = 4096;

// A calibration set, `/stimulus` and a stimulus's `driven` bits hold every
// tunable: a longer table must grow them first.
const _: () = assert!(TUNABLES <= skyloop_io::messages::MAX_TUNABLES && TUNABLES <= 32);

/// Whether tunable `i` can be changed in `schedule`'s run: the built-in laws
/// have all of them, another law only the fail-safe's current; over CAN the
/// controller may be a real ECU, tuned by its own tools, so none.
pub fn writable(schedule: &Schedule, i: usize) -> bool {
    schedule
        .controller
        .tunable_refused(schedule.run.transport, i)
        .is_none()
}

/// The tunables of `schedule`'s controller, as the slave serves them, then
/// the residual signals of a device under test's bus ([`residual::params`]).
pub fn params(schedule: &Schedule) -> Vec<Param> {
    let mut all = tunables(schedule);
    if let Some(plan) = residual_plan(schedule) {
        all.extend(residual::params(plan));
    }
    all
}

/// The bus whose residual signals XCP sets: a device under test's.
pub fn residual_plan(schedule: &Schedule) -> Option<&skyloop_io::can::plan::BusPlan> {
    (schedule.controller == ControllerKind::External)
        .then_some(schedule.can.bus.as_ref())
        .flatten()
}

fn tunables(schedule: &Schedule) -> Vec<Param> {
    let values = tune::values(&schedule.controller_params);
    let current_max_a = schedule.calibration.damper.current_max_a;
    (0..TUNABLES)
        .map(|i| {
            let t = &tune::TABLE[i];
            let (min, max) = tune::bounds(i, current_max_a);
            Param {
                name: t.name.into(),
                unit: t.unit.into(),
                doc: t.doc.into(),
                min,
                max,
                switch: t.kind == TunableKind::Switch,
                writable: writable(schedule, i),
                value: values[i],
            }
        })
        .collect()
}

/// One change a controller applied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerChange {
    /// The slave's number of the change, from 1.
    pub seq: u32,
    /// The controller's task cycle (period index) it took effect at.
    pub task_cycle: u64,
    /// The sensor cycle of the first frame processed with it.
    pub frame_cycle: u64,
    /// The parameter (`skyloop_controller::tune::TABLE`'s name).
    pub parameter: String,
    /// Its value before.
    pub old: f64,
    /// Its value after.
    pub new: f64,
}

#[derive(Debug, Clone, Copy)]
struct Kept {
    seq: u32,
    task_cycle: u64,
    frame_cycle: u64,
    param: usize,
    old: f64,
    new: f64,
}

/// What a calibration changes: the controller task of a run.
pub trait Tunable {
    /// Sets tunable `i` (`skyloop_controller::tune::TABLE`) to a checked value
    /// before the next frame; false where this law has no such parameter.
    fn tune(&mut self, i: usize, value: f64) -> bool;
}

/// The controller's side: where new sets arrive, what it has applied.
pub struct Tuner<'a> {
    sub: Option<&'a Sub<CalibrationMsg>>,
    values: [f64; TUNABLES],
    seq: u32,
    kept: Vec<Kept>,
    /// Changes applied beyond what is kept.
    pub overflow: u64,
}

impl<'a> Tuner<'a> {
    /// A tuner of `schedule`'s controller reading `sub` (none: nothing ever changes).
    pub fn new(schedule: &Schedule, sub: Option<&'a Sub<CalibrationMsg>>) -> Self {
        Tuner {
            sub,
            values: tune::values(&schedule.controller_params),
            seq: 0,
            kept: Vec::with_capacity(KEPT),
            overflow: 0,
        }
    }

    /// The number of the last change applied (what a command carries).
    #[inline]
    pub fn seq(&self) -> u16 {
        self.seq.min(u16::MAX as u32) as u16
    }

    /// Before activation `task_cycle` processes frame `frame_cycle`: applies
    /// the newest set, if a new one came. No allocation, one receive.
    #[inline]
    pub fn poll(&mut self, task: &mut impl Tunable, task_cycle: u64, frame_cycle: u64) {
        // iceoryx2 allocates when the slave's publisher first connects: the transport's count.
        let latest = |sub| crate::alloc_count::in_transport(|| shm::latest(sub));
        let Some(msg) = self.sub.and_then(latest) else {
            return;
        };
        if msg.seq <= self.seq {
            return;
        }
        for i in 0..TUNABLES.min(msg.count as usize) {
            let new = msg.values[i];
            if new.to_bits() != self.values[i].to_bits() && task.tune(i, new) {
                let k = Kept {
                    seq: msg.seq,
                    task_cycle,
                    frame_cycle,
                    param: i,
                    old: self.values[i],
                    new,
                };
                if self.kept.len() < KEPT {
                    self.kept.push(k);
                } else {
                    self.overflow += 1;
                }
                self.values[i] = new;
            }
        }
        self.seq = msg.seq;
    }

    /// The changes applied, in order.
    pub fn applied(&self) -> Vec<ControllerChange> {
        self.kept
            .iter()
            .map(|k| ControllerChange {
                seq: k.seq,
                task_cycle: k.task_cycle,
                frame_cycle: k.frame_cycle,
                parameter: tune::TABLE[k.param].name.into(),
                old: k.old,
                new: k.new,
            })
            .collect()
    }
}

/// Why a change read back from a run's files cannot have been taken (an
/// unknown parameter, a value outside the bounds the slave enforces, a
/// switch other than 0 or 1), naming its number and parameter; none for a
/// change the slave could have taken in `schedule`'s run.
pub fn check_change(schedule: &Schedule, c: &ControllerChange) -> Result<(), String> {
    let Some(i) = tune::index(&c.parameter) else {
        return Err(format!(
            "calibration {}: no tunable `{}`",
            c.seq, c.parameter
        ));
    };
    let (min, max) = tune::bounds(i, schedule.calibration.damper.current_max_a);
    let switch_ok = tune::TABLE[i].kind != TunableKind::Switch || c.new == 0.0 || c.new == 1.0;
    if !(c.new.is_finite() && c.new >= min && c.new <= max && switch_ok) {
        return Err(format!(
            "calibration {}: {} = {} is outside {min} to {max}, which the slave refuses",
            c.seq,
            c.parameter,
            skyloop_core::numbers::exact(c.new)
        ));
    }
    Ok(())
}

/// Applies to `task` the changes of `applied` made at activation `task_cycle` (replay).
pub fn apply_at(task: &mut impl Tunable, applied: &[ControllerChange], task_cycle: u64) {
    for a in applied.iter().filter(|a| a.task_cycle == task_cycle) {
        if let Some(i) = tune::index(&a.parameter) {
            task.tune(i, a.new);
        }
    }
}

/// A calibration set as it travels: `values` in `tune::TABLE` order.
pub fn message(seq: u32, values: &[f64]) -> CalibrationMsg {
    let mut m = CalibrationMsg {
        seq,
        count: values.len().min(skyloop_io::messages::MAX_TUNABLES) as u32,
        values: [0.0; skyloop_io::messages::MAX_TUNABLES],
    };
    m.values[..m.count as usize].copy_from_slice(&values[..m.count as usize]);
    m
}

/// What a run's XCP slave did (the plant's `xcp` in its result and the summary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct XcpSummary {
    /// Where it listened (UDP).
    pub listen: String,
    /// Command packets answered.
    pub commands: u64,
    /// DTOs sent.
    pub dtos: u64,
    /// DTOs the socket would not take at once: a master that did not keep up.
    pub dtos_dropped: u64,
    /// Every change the slave took, in order (what the controller applied is its `calibrations`).
    pub changes: Vec<SlaveChange>,
    /// Writes the slave refused because the run had taken all the changes it
    /// keeps (`skyloop_io::xcp::map::MAX_CHANGES`).
    #[serde(default)]
    pub changes_refused: u64,
    /// Times the slave stopped the DAQ lists of a master that fell silent.
    #[serde(default)]
    pub daq_silent_stops: u64,
}

/// One change the slave took.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlaveChange {
    /// Its number, from 1.
    pub seq: u32,
    /// The parameter.
    pub parameter: String,
    /// Its value before.
    pub old: f64,
    /// Its value after.
    pub new: f64,
}

impl XcpSummary {
    /// The summary of a slave's figures.
    pub fn of(s: &skyloop_io::xcp::XcpStats) -> Self {
        XcpSummary {
            listen: s.listen.clone(),
            commands: s.commands,
            dtos: s.dtos,
            dtos_dropped: s.dtos_dropped,
            changes: s
                .changes
                .iter()
                .map(|c| SlaveChange {
                    seq: c.seq,
                    parameter: s.params.get(c.param).cloned().unwrap_or_default(),
                    old: c.old,
                    new: c.new,
                })
                .collect(),
            changes_refused: s.changes_refused,
            daq_silent_stops: s.daq_silent_stops,
        }
    }
}

/// Starts the XCP slave of a plant node, if its schedule asks for one: the
/// A2L served by GET_ID is the one `skyloop a2l` writes; new calibrations
/// go to the controller on the run's `calibration` service, and new residual
/// signal values into `residuals`, for the plant's end of the ECU's bus.
pub fn start_slave(
    schedule: &Schedule,
    run_id: &str,
    residuals: Option<std::sync::Arc<residual::Residuals>>,
) -> crate::error::Result<Option<skyloop_io::xcp::Xcp>> {
    use skyloop_io::xcp::slave::Identity;
    let Some(o) = &schedule.xcp else {
        return Ok(None);
    };
    let failed = |why: String| crate::error::RunError::Xcp(format!("XCP on {}: {why}", o.listen));
    let params = params(schedule);
    // The slave binds first, so that port 0's choice is the A2L's port.
    let socket = std::net::UdpSocket::bind(&o.listen).map_err(|e| failed(e.to_string()))?;
    let listen = socket
        .local_addr()
        .map(|a| a.to_string())
        .map_err(|e| failed(e.to_string()))?;
    let a2l = a2l::of_schedule(schedule, &listen).map_err(failed)?;
    let identity = Identity {
        text: format!("skyloop {} {}", env!("CARGO_PKG_VERSION"), schedule.name),
        a2l_name: skyloop_schedule::names::from_text(&schedule.name),
        a2l: a2l.into_bytes(),
        events: Vec::new(),
    };
    let run_id = run_id.to_string();
    let publish: skyloop_io::xcp::MakePublish = Box::new(move || {
        let link = skyloop_io::shm::Link::open(&run_id, "plant_xcp").map_err(|e| e.to_string())?;
        let publisher = link
            .publisher::<CalibrationMsg>(SERVICE)
            .map_err(|e| e.to_string())?;
        Ok(Box::new(move |seq: u32, values: &[f64]| {
            let _keep = &link;
            let (tunables, rest) = values.split_at(TUNABLES.min(values.len()));
            let _ = shm::send(&publisher, message(seq, tunables));
            if let Some(r) = &residuals {
                r.store(seq, rest);
            }
        }))
    });
    let ratio = schedule.realtime.ratio();
    skyloop_io::xcp::Xcp::start_on(socket, identity, params, ratio, Some(publish))
        .map(Some)
        .map_err(|e| failed(e.why))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_change_read_back_outside_the_slaves_bounds_is_refused_by_name() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../schedules/ride_grade_b_80kmh.toml");
        let s = Schedule::resolve(&path, &[], None).unwrap().schedule;
        let change = |parameter: &str, new: f64| ControllerChange {
            seq: 3,
            task_cycle: 10,
            frame_cycle: 50,
            parameter: parameter.into(),
            old: 0.5,
            new,
        };
        assert_eq!(
            check_change(&s, &change("failsafe.passive_current_a", 0.6)),
            Ok(())
        );
        let e = check_change(&s, &change("failsafe.passive_current_a", 1e300)).unwrap_err();
        assert!(
            e.contains("calibration 3: failsafe.passive_current_a = 1e300 is outside"),
            "{e}"
        );
        assert!(check_change(&s, &change("failsafe.passive_current_a", f64::NAN)).is_err());
        assert!(check_change(&s, &change("nnpid.skyhook_roll_share", 0.5)).is_err());
        let e = check_change(&s, &change("nobody.knows", 1.0)).unwrap_err();
        assert!(e.contains("no tunable `nobody.knows`"), "{e}");
    }
}

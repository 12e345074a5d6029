//! The controller task: the ECU's control law on its own calibration, one frame at a time.

use skyloop_controller::estimator::Estimate;
use skyloop_controller::failsafe::ControllerInput;
use skyloop_controller::{Command, ConstantLaw, Controller};
use skyloop_core::channel::SensorFrame;
use skyloop_fmu::{FmuError, FmuLaw};
use skyloop_io::messages::{CommandMsg, SensorMsg};

use crate::decisions::hash_f64;
use skyloop_schedule::{ControllerKind, Schedule};

/// The input the controller task processes: `frame` with its alive counter,
/// `fresh` when it is a new frame, `link_ok` when the link passed it. A frame
/// seen again carries no new link error: its check counted once. The one rule
/// of the controller node, the in-process link and replay, which bit-for-bit
/// replay depends on keeping equal.
#[inline]
pub fn controller_input(
    frame: SensorFrame,
    alive_counter: u8,
    fresh: bool,
    link_ok: bool,
) -> ControllerInput {
    ControllerInput {
        frame,
        alive_counter,
        fresh,
        link_ok: link_ok || !fresh,
    }
}

/// A digest of everything a controller input holds.
#[inline]
pub fn input_hash(i: &ControllerInput) -> u64 {
    use skyloop_core::channel::CHANNELS;
    let mut all = [0.0; CHANNELS + 5];
    all[..CHANNELS].copy_from_slice(&i.frame.values);
    all[CHANNELS..].copy_from_slice(&[
        i.frame.time_s,
        i.frame.valid as f64,
        i.alive_counter as f64,
        i.fresh as u8 as f64,
        i.link_ok as u8 as f64,
    ]);
    hash_f64(&all)
}

/// The command message with which activation `task_cycle` answers frame `m`
/// with `cmd`; its timing (`sent_ns`, `wake_latency_ns`, `exec_ns`) is the
/// sender's to set.
#[inline]
pub fn command_msg(cmd: &Command, m: &SensorMsg, task_cycle: u64) -> CommandMsg {
    CommandMsg {
        sensor_published_ns: m.published_ns,
        task_cycle,
        desired_force_n: cmd.desired_force_n,
        gains: cmd.gains,
        ..CommandMsg::new(
            m.cycle,
            cmd.current_cmd_a,
            skyloop_core::failsafe::wire_number(cmd.failsafe.map(|f| f.code())),
        )
    }
}

/// The controller of a run, by its law: each one under the fail-safe. One
/// per run, made before the loop: the size of the larger is no cost.
#[allow(clippy::large_enum_variant)]
enum Laws {
    /// Sky-hook or NN-PID.
    Builtin(Controller),
    /// `law = "constant"`.
    Constant(Controller<ConstantLaw>),
    /// `law = "fmu"`: a virtual ECU.
    Fmu(Controller<FmuLaw>),
}

/// The controller task of a run.
pub struct ControllerTask {
    controller: Laws,
}

impl ControllerTask {
    /// The controller for a schedule, or none for the passive car. An FMU's
    /// code is loaded and initialised here, and may fail.
    pub fn new(schedule: &Schedule, kind: ControllerKind) -> Result<Option<Self>, FmuError> {
        let mut p = schedule.controller_params;
        p.law = match kind {
            // The ECU on the bus is no task of skyloop's.
            ControllerKind::Passive | ControllerKind::External => return Ok(None),
            ControllerKind::Constant => {
                // A schedule of another law run as constant holds the fail-safe's current.
                let current_a = schedule
                    .constant_currents_a
                    .unwrap_or([p.failsafe.passive_current_a; 4]);
                return Ok(Some(ControllerTask {
                    controller: Laws::Constant(Controller::with_law(
                        p.failsafe,
                        ConstantLaw { current_a },
                    )),
                }));
            }
            ControllerKind::Fmu => {
                let spec = schedule
                    .controller_fmu
                    .as_ref()
                    .ok_or_else(|| FmuError::new(&schedule.path, "law = \"fmu\" names no FMU"))?;
                let period_s = schedule.realtime.controller.period_ns as f64 * 1e-9;
                let law = FmuLaw::open(spec, period_s, p.failsafe.passive_current_a)?;
                return Ok(Some(ControllerTask {
                    controller: Laws::Fmu(Controller::with_law(p.failsafe, law)),
                }));
            }
            ControllerKind::Skyhook => skyloop_controller::Law::Skyhook,
            ControllerKind::NnPid => skyloop_controller::Law::NnPid,
        };
        Ok(Some(ControllerTask {
            controller: Laws::Builtin(Controller::new(p, &schedule.calibration, schedule.weights)),
        }))
    }

    /// The built-in controller of `kind` (sky-hook or NN-PID) for a schedule,
    /// as training carries it between runs; none for other kinds.
    pub fn builtin(schedule: &Schedule, kind: ControllerKind) -> Option<Controller> {
        match kind {
            ControllerKind::Skyhook | ControllerKind::NnPid => Self::new(schedule, kind)
                .ok()
                .flatten()
                .and_then(Self::finish),
            _ => None,
        }
    }

    /// Why the law can answer no more (an FMU returned an error): the run stops.
    #[inline]
    pub fn fault(&self) -> Option<&FmuError> {
        match &self.controller {
            Laws::Fmu(c) => c.law().fault(),
            _ => None,
        }
    }

    /// Answers one sensor frame.
    #[inline]
    pub fn process(&mut self, input: &ControllerInput) -> Command {
        match &mut self.controller {
            Laws::Builtin(c) => c.step(input),
            Laws::Constant(c) => c.step(input),
            Laws::Fmu(c) => c.step(input),
        }
    }

    /// Answers the true state (`sensors.ideal`): no estimation, no fail-safe.
    #[inline]
    pub fn process_ideal(&mut self, est: &Estimate) -> Command {
        match &mut self.controller {
            Laws::Builtin(c) => c.step_ideal(est),
            Laws::Constant(c) => Command {
                current_cmd_a: c.law().current_a,
                ..Command::default()
            },
            // Refused by simulate before the run: a virtual ECU takes sensor frames.
            Laws::Fmu(_) => Command::default(),
        }
    }

    /// The built-in controller itself (training carries it between runs).
    pub fn controller_mut(&mut self) -> Option<&mut Controller> {
        match &mut self.controller {
            Laws::Builtin(c) => Some(c),
            Laws::Constant(_) | Laws::Fmu(_) => None,
        }
    }

    /// Ends the task, handing back the built-in controller as it stands.
    pub fn finish(self) -> Option<Controller> {
        match self.controller {
            Laws::Builtin(c) => Some(c),
            Laws::Constant(_) | Laws::Fmu(_) => None,
        }
    }
}

impl crate::calibrate::Tunable for ControllerTask {
    fn tune(&mut self, i: usize, value: f64) -> bool {
        match &mut self.controller {
            Laws::Builtin(c) => c.tune(i, value),
            Laws::Constant(c) => c.tune(i, value),
            Laws::Fmu(c) => c.tune(i, value),
        }
    }
}

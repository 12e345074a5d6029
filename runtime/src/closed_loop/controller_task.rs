//! The controller task: the ECU's control law on its own calibration, one frame at a time.

use skyloop_controller::estimator::Estimate;
use skyloop_controller::failsafe::ControllerInput;
use skyloop_controller::{Command, ConstantLaw, Controller};

use crate::schedule::{ControllerKind, Schedule};

/// The controller of a run, by its law: each one under the fail-safe. One
/// per run, made before the loop: the size of the larger is no cost.
#[allow(clippy::large_enum_variant)]
enum Laws {
    /// Sky-hook or NN-PID.
    Builtin(Controller),
    /// `law = "constant"`.
    Constant(Controller<ConstantLaw>),
}

/// The controller task of a run.
pub struct ControllerTask {
    controller: Laws,
}

impl ControllerTask {
    /// The controller for a schedule, or none for the passive car.
    pub fn new(schedule: &Schedule, kind: ControllerKind) -> Option<Self> {
        let mut p = schedule.controller_params;
        p.law = match kind {
            ControllerKind::Passive => return None,
            ControllerKind::Constant => {
                // A schedule of another law run as constant holds the fail-safe's current.
                let current_a = schedule.constant_currents_a.unwrap_or([p.failsafe.passive_current_a; 4]);
                return Some(ControllerTask { controller: Laws::Constant(Controller::with_law(p.failsafe, ConstantLaw { current_a })) });
            }
            ControllerKind::Skyhook => skyloop_controller::Law::Skyhook,
            ControllerKind::NnPid => skyloop_controller::Law::NnPid,
        };
        Some(ControllerTask { controller: Laws::Builtin(Controller::new(p, &schedule.calibration, schedule.weights)) })
    }

    /// Answers one sensor frame.
    #[inline]
    pub fn process(&mut self, input: &ControllerInput) -> Command {
        match &mut self.controller {
            Laws::Builtin(c) => c.step(input),
            Laws::Constant(c) => c.step(input),
        }
    }

    /// Answers the true state (`sensors.ideal`): no estimation, no fail-safe.
    #[inline]
    pub fn process_ideal(&mut self, est: &Estimate) -> Command {
        match &mut self.controller {
            Laws::Builtin(c) => c.step_ideal(est),
            Laws::Constant(c) => Command { current_cmd_a: c.law().current_a, ..Command::default() },
        }
    }

    /// The built-in controller itself (training carries it between runs).
    pub fn controller_mut(&mut self) -> Option<&mut Controller> {
        match &mut self.controller {
            Laws::Builtin(c) => Some(c),
            Laws::Constant(_) => None,
        }
    }

    /// Ends the task, handing back the built-in controller as it stands.
    pub fn finish(self) -> Option<Controller> {
        match self.controller {
            Laws::Builtin(c) => Some(c),
            Laws::Constant(_) => None,
        }
    }
}

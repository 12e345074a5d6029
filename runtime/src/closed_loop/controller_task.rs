//! The controller task: the ECU's control law on its own calibration, one frame at a time.

use skyloop_controller::failsafe::ControllerInput;
use skyloop_controller::{Command, Controller};

use crate::schedule::{ControllerKind, Schedule};

/// The controller task of a run.
pub struct ControllerTask {
    controller: Controller,
}

impl ControllerTask {
    /// The controller for a schedule, or none for the passive car.
    pub fn new(schedule: &Schedule, kind: ControllerKind) -> Option<Self> {
        let mut p = schedule.controller_params;
        p.law = match kind {
            ControllerKind::Passive => return None,
            ControllerKind::Skyhook => skyloop_controller::Law::Skyhook,
            ControllerKind::NnPid => skyloop_controller::Law::NnPid,
        };
        Some(ControllerTask { controller: Controller::new(p, &schedule.calibration, schedule.weights) })
    }

    /// Answers one sensor frame.
    #[inline]
    pub fn process(&mut self, input: &ControllerInput) -> Command {
        self.controller.step(input)
    }

    /// The controller itself (training carries it between runs).
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// Ends the task, handing back the controller as it stands.
    pub fn finish(self) -> Controller {
        self.controller
    }
}

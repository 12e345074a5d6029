//! The closed loop, once: a plant task and a controller task, each created from
//! the resolved schedule, stepped one cycle at a time, and finished into its
//! result. `skyloop simulate` steps them in turn in one process ([`simulate`]);
//! the plant and controller nodes step the same tasks in their own processes,
//! paced by a clock or in lockstep, linked by shared memory or CAN.
//!
//! Whatever runs them, the command computed from cycle k's sensor frame acts
//! from step k+1: the one-cycle delay of a real ECU.

mod controller_task;
mod plant_task;
mod take_up;
mod trace;

pub use controller_task::ControllerTask;
pub use plant_task::{Keep, PlantOutcome, PlantTask};
pub use take_up::{Applied, CommandSlot, SlotEvent, TakeUp};
pub use trace::Trace;

use skyloop_controller::failsafe::ControllerInput;
use skyloop_controller::Controller;

use crate::schedule::{ControllerKind, Schedule};

/// Runs a schedule in one process, as fast as possible. `controller` carries over
/// between runs when given (training); otherwise a fresh one is built.
pub fn simulate(schedule: &Schedule, kind: ControllerKind, controller: Option<&mut Controller>) -> Trace {
    let mut plant = PlantTask::new(schedule, kind, Keep::Trace);
    let mut own = if controller.is_none() { ControllerTask::new(schedule, kind) } else { None };
    let mut ctl: Option<&mut Controller> = match controller {
        Some(c) if kind != ControllerKind::Passive => Some(c),
        Some(_) => None,
        None => own.as_mut().map(ControllerTask::controller_mut),
    };
    let mut current_a = [plant.passive_current_a(); 4];
    let mut failsafe_cycles = 0;
    let mut non_finite = None;
    for k in 0..schedule.cycles() {
        let frame = plant.step(current_a);
        if let Some((field, value)) = plant.non_finite_field() {
            non_finite = Some((k, field, value));
            break;
        }
        if let Some(c) = ctl.as_deref_mut() {
            let cmd = if schedule.ideal_sensors {
                c.step_ideal(&plant.ideal_estimate())
            } else {
                c.step(&ControllerInput { frame, alive_counter: k as u8, fresh: true, link_ok: true })
            };
            current_a = cmd.current_cmd_a;
            failsafe_cycles += cmd.failsafe.is_some() as u64;
        }
    }
    let mut trace = plant.finish().trace.expect("the trace was asked for");
    trace.failsafe_cycles = failsafe_cycles;
    trace.non_finite = non_finite;
    trace
}

//! The controller node: the shell around the controller's loop
//! ([`crate::closed_loop::controller_loop`]). It opens the transport, waits
//! for the start, runs the loop on the monotonic clock (its own period, each
//! frame's event, or lockstep) and writes `controller.json`.

use skyloop_io::messages::HeartbeatMsg;

use super::bus::ControllerCan;
use super::link::{LockstepCanController, ShmController};
use super::watch::NodeControl;
use super::{write_result, NodeArgs, Role, Shell};
use crate::alloc_count;
use crate::closed_loop::clock::{Clock, Monotonic};
use crate::closed_loop::controller_loop::{
    ControllerLockstep, ControllerLoop, ControllerPeriodic, FrameTrigger,
};
use crate::closed_loop::pacing::spin_polls;
use crate::closed_loop::ControllerTask;
use crate::error::{Result, RunError};
use skyloop_schedule::{Mode, Transport};

pub use crate::closed_loop::controller_loop::ControllerResult;

/// Runs the controller node.
pub fn run(args: &NodeArgs) -> Result<()> {
    let (mut shell, task) =
        Shell::open(
            args,
            Role::Controller,
            |schedule| match ControllerTask::new(schedule, schedule.controller)? {
                Some(task) => Ok(task),
                None => Err(RunError::Unsupported {
                    path: schedule.path.clone(),
                    why: "the passive car has no controller to run",
                }),
            },
        )?;
    super::note_fmu_host(Role::Controller, &mut shell.notes);
    let shared_cpu =
        super::pin_lockstep(&shell.schedule, Role::Controller.name(), &mut shell.notes);
    let ports = shell.link.controller_ports()?;
    let schedule = &shell.schedule;
    let run = &schedule.run;
    // The bus is open before the node says it is ready, so that no frame of the run passes it by.
    let mut bus = match run.transport {
        Transport::Can => Some(ControllerCan::open(&run.can_iface, schedule)?),
        Transport::Shm => None,
    };
    let Some(start_ns) = shell.start_ns(&ports.control, &ports.heartbeat, 0)? else {
        return Ok(());
    };
    // One record a frame processed, at most one an activation: in lockstep one
    // a frame; in real time one a period, and a plant that overruns stretches
    // the run, so room for twice its periods.
    let capacity = match run.mode {
        Mode::Lockstep => schedule.cycles() + 16,
        Mode::Realtime => 2 * schedule.cycles() / schedule.realtime.ratio() + 1024,
    };
    let decisions = super::decision_log(
        &args.out.join(crate::decisions::CONTROLLER_FILE),
        capacity,
        &mut shell.notes,
    );
    // What each activation took in, on CAN: a socket that loses messages
    // leaves inputs the plant's frames cannot give again (see `InputRecord`).
    let inputs = bus.is_some().then(|| {
        super::decision_log(
            &args.out.join(crate::decisions::INPUTS_FILE),
            capacity,
            &mut shell.notes,
        )
    });
    let Shell {
        schedule,
        notes,
        policy,
        ..
    } = shell;
    let control = NodeControl::new(
        &ports.control,
        &ports.heartbeat,
        HeartbeatMsg::CONTROLLER,
        args.standalone,
    );
    let tuner = crate::calibrate::Tuner::new(
        &schedule,
        // A session's calibrations come on the same service as the XCP slave's.
        (schedule.xcp.is_some() || args.held).then_some(&ports.calibration),
    );
    let clock = Monotonic;
    let mut controller = ControllerLoop::new(&schedule, clock, &control, task, decisions, tuner);
    if let Some(log) = inputs {
        controller.keep_inputs(log);
    }
    controller.planted = crate::planted::Planted::from_env().map_err(RunError::Planted)?;
    if let (true, Some(b)) = (controller.planted.lose_sensor, bus.as_mut()) {
        b.plant_loss();
    }
    let ratio = schedule.realtime.ratio();
    let mut periodic = ControllerPeriodic::new(start_ns, schedule.realtime.controller, ratio);
    let mut lockstep = ControllerLockstep {
        spin_polls: spin_polls(shared_cpu),
    };
    clock.sleep_until(start_ns);
    match (schedule.run.mode, bus.as_mut()) {
        (Mode::Realtime, None) if controller.sleeps_on_events() => {
            controller.run_loop(&mut FrameTrigger { ratio }, &mut ShmController(&ports))
        }
        (Mode::Realtime, None) => controller.run_loop(&mut periodic, &mut ShmController(&ports)),
        (Mode::Realtime, Some(b)) => controller.run_loop(&mut periodic, b),
        (Mode::Lockstep, None) => controller.run_loop(&mut lockstep, &mut ShmController(&ports)),
        (Mode::Lockstep, Some(b)) => controller.run_loop(
            &mut lockstep,
            &mut LockstepCanController {
                bus: b,
                progress: &ports.lockstep,
            },
        ),
    }
    let allocations = alloc_count::unwatch();
    let (result, flushed, model_error) =
        controller.finish(policy, notes, allocations, bus.as_ref().map(|b| b.counters));
    write_result(&args.out.join("controller.json"), &result)?;
    if let Some(why) = model_error {
        return Err(RunError::ModelFailed {
            role: "controller",
            why,
        });
    }
    flushed
}

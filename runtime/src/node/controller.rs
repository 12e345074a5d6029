//! The controller node: wakes on its own period and phase, reads the newest
//! sensor frame (waiting for it, when the plant woke late, until 150 us before
//! the plant's next step), runs the controller and publishes the damper command
//! with its timing. In lockstep it answers every frame as soon as it arrives.

use anyhow::{bail, Context, Result};
use serde::Serialize;
use skyloop_controller::failsafe::ControllerInput;
use skyloop_io::messages::{CommandMsg, ControlMsg, HeartbeatMsg, SensorMsg};
use skyloop_io::shm::{latest, send, Link};
use skyloop_plant::sensors::SensorFrame;

use super::bus::{ControllerCan, Transport};
use super::{Mode, NodeArgs};
use crate::commands::simulate::pick_controller;
use crate::rt::{self, now_ns, sleep_until, spin_until};
use crate::schedule::{Delay, Schedule};
use crate::sim::controller_for;
use crate::timing::{Hist, Stats};
use crate::{alloc_count, node::plant::write_result};

/// How long before the plant's next step the controller gives up waiting for a late frame (ns).
const FRAME_WAIT_MARGIN_NS: u64 = 150_000;

/// What the controller node leaves in `controller.json`.
#[derive(Debug, Serialize, serde::Deserialize, Clone)]
pub struct ControllerResult {
    /// Cycles run.
    pub cycles: u64,
    /// Commands sent.
    pub commands: u64,
    /// Wake-ups skipped because the previous cycle ran past them.
    pub skipped_periods: u64,
    /// Wake-up latency as measured here.
    pub wake_latency_us: Stats,
    /// Execution time as measured here.
    pub exec_us: Stats,
    /// Scheduling policy used.
    pub sched_policy: String,
    /// Allocations in the loop after start, skyloop's own.
    pub rt_allocations: u64,
    /// Allocations inside the transport (iceoryx2) in the loop.
    pub transport_allocations: u64,
    /// Sends that failed.
    pub send_failures: u64,
    /// Set-up notes.
    pub notes: Vec<String>,
    /// The CAN link's receive counters, with `--transport can`.
    pub can: Option<skyloop_io::can::e2e::LinkCounters>,
}

/// The newest sensor frame on shared memory or the bus, with its link check.
#[inline]
fn poll_sensor(ports: &skyloop_io::shm::ControllerPorts, bus: &mut Option<ControllerCan>) -> Option<(SensorMsg, bool)> {
    match bus.as_mut() {
        None => alloc_count::in_transport(|| latest(&ports.sensor)).map(|m| (m, true)),
        Some(b) => alloc_count::in_transport(|| b.poll()).map(|f| {
            (
                SensorMsg {
                    cycle: f.cycle,
                    published_ns: 0,
                    time_s: f.cycle as f64 * 1e-3,
                    values: f.values,
                    valid: f.valid,
                    alive_counter: f.counter,
                    reserved: [0; 3],
                },
                f.link_ok,
            )
        }),
    }
}

fn frame_of(m: &SensorMsg) -> SensorFrame {
    SensorFrame { time_s: m.time_s, values: m.values, valid: m.valid }
}

/// Runs the controller node.
pub fn run(args: &NodeArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?.shortened(args.duration_s)?;
    let kind = pick_controller(args.controller.as_deref(), &schedule)?;
    let Some(mut controller) = controller_for(&schedule, kind) else {
        bail!("the passive car has no controller to run");
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    rt::handle_stop_signals();
    let link = Link::open(&args.run_id, "skyloop-controller")?;
    let ports = link.controller_ports()?;
    // The bus is open before the node says it is ready, so that no frame of the run passes it by.
    let mut bus = match args.transport {
        Transport::Can => Some(ControllerCan::open(&args.can_iface, &schedule)?),
        Transport::Shm => None,
    };
    let task = schedule.realtime.controller;
    // Plant frames per controller period: a slower controller answers every
    // `ratio`-th frame, the ones the plant counts as due.
    let ratio = (task.period_ns / schedule.realtime.plant.period_ns).max(1);
    let delays = schedule.realtime.controller_delays.clone();
    let setup = if args.mode == Mode::Realtime { Some(rt::make_realtime(task.priority, task.cpu)) } else { None };
    let notes = setup.as_ref().map(|s| s.notes.clone()).unwrap_or_default();
    for n in &notes {
        eprintln!("controller: {n}");
    }
    let policy = setup.as_ref().map(|s| s.policy.clone()).unwrap_or_else(|| "none (lockstep)".into());
    let heartbeat = |state: u32, cycle: u64, p99_us: f64, misses: u64| super::heartbeat(&ports.heartbeat, HeartbeatMsg::CONTROLLER, state, cycle, p99_us, misses);
    let start_ns = if args.standalone {
        now_ns()
    } else {
        match super::wait_for_start(&ports.control, &ports.heartbeat, HeartbeatMsg::CONTROLLER)? {
            Some(t) => t,
            None => return Ok(()),
        }
    };

    let (mut wake, mut exec) = (Hist::new(), Hist::new());
    let (mut j, mut commands, mut send_failures) = (0u64, 0u64, 0u64);
    // The period index since the start, skipped wake-ups counted: what `[[inject]]`
    // cycles and a command's `task_cycle` mean. `j` counts activations.
    let (mut task_cycle, mut skipped_periods) = (0u64, 0u64);
    let mut last_cycle: Option<u64> = None;
    let mut newest: Option<(SensorMsg, bool)> = None;
    let mut planned = start_ns + task.phase_ns;
    sleep_until(planned.min(start_ns));
    alloc_count::watch();
    loop {
        if rt::stop_requested() {
            break;
        }
        if let Some(c) = alloc_count::in_transport(|| latest(&ports.control)) {
            if c.command == ControlMsg::STOP {
                break;
            }
        }
        let (woke, wake_ns) = match args.mode {
            Mode::Realtime => {
                sleep_until(planned);
                let t = now_ns();
                (t, t as i64 - planned as i64)
            }
            Mode::Lockstep => {
                // Answer each frame as soon as it arrives; look at run control now and then.
                let mut spins = 0u32;
                loop {
                    if let Some(m) = poll_sensor(&ports, &mut bus) {
                        newest = Some(m);
                        if Some(m.0.cycle) != last_cycle {
                            break;
                        }
                    }
                    spins = spins.wrapping_add(1);
                    if spins % 4096 == 0 && (rt::stop_requested() || alloc_count::in_transport(|| latest(&ports.control)).map(|c| c.command == ControlMsg::STOP).unwrap_or(false)) {
                        break;
                    }
                    // Lockstep is not real time: leave the cores to whoever has work.
                    std::thread::yield_now();
                }
                (now_ns(), 0)
            }
        };
        if args.mode == Mode::Realtime {
            // Take the newest frame; if this period's has not come yet (the plant woke
            // late, or skipped a period and runs a frame behind), wait for it until the
            // period's deadline margin, then make do.
            let wait_until = woke + task.period_ns.saturating_sub(task.phase_ns).saturating_sub(FRAME_WAIT_MARGIN_NS);
            loop {
                if let Some(m) = poll_sensor(&ports, &mut bus) {
                    newest = Some(m);
                }
                let fresh = newest.map(|m| Some(m.0.cycle) != last_cycle && m.0.cycle % ratio == 0).unwrap_or(false);
                if fresh || now_ns() >= wait_until || rt::stop_requested() {
                    break;
                }
                std::hint::spin_loop();
            }
        }
        if let Some((m, link_ok)) = newest {
            let fresh = Some(m.cycle) != last_cycle;
            if args.mode == Mode::Lockstep && !fresh {
                break;
            }
            let cmd = controller.step(&ControllerInput { frame: frame_of(&m), alive_counter: m.alive_counter, fresh, link_ok: link_ok || !fresh });
            last_cycle = Some(m.cycle);
            let extra = Delay::at(&delays, task_cycle);
            if extra > 0 {
                spin_until(now_ns() + extra);
            }
            let exec_ns = now_ns() - woke;
            let msg = CommandMsg {
                cycle: m.cycle,
                sensor_published_ns: m.published_ns,
                sent_ns: now_ns(),
                wake_latency_ns: wake_ns,
                exec_ns,
                task_cycle,
                current_cmd_a: cmd.current_cmd_a,
                desired_force_n: cmd.desired_force_n,
                gains: cmd.gains,
                failsafe: skyloop_core::failsafe::wire_number(cmd.failsafe.map(|f| f.code())),
                reserved: [0; 7],
            };
            match bus.as_mut() {
                Some(b) => {
                    b.send(m.cycle, &msg.current_cmd_a, msg.failsafe);
                    commands += 1;
                }
                None => {
                    if alloc_count::in_transport(|| send(&ports.command, msg)).is_ok() {
                        commands += 1;
                    } else {
                        send_failures += 1;
                    }
                }
            }
            exec.record_ns(exec_ns as i64);
        }
        wake.record_ns(wake_ns);
        if j % 100 == 0 {
            heartbeat(HeartbeatMsg::RUNNING, j, wake.p99_us(), 0);
        }
        j += 1;
        task_cycle += 1;
        if args.mode == Mode::Realtime {
            planned += task.period_ns;
            let now = now_ns();
            if now > planned {
                // Skip the wake-ups already missed.
                let skipped = (now - planned) / task.period_ns + 1;
                planned += skipped * task.period_ns;
                task_cycle += skipped;
                skipped_periods += skipped;
            }
        }
    }
    let (rt_allocations, transport_allocations) = alloc_count::unwatch();
    heartbeat(HeartbeatMsg::DONE, j, wake.p99_us(), 0);
    let result = ControllerResult {
        cycles: j,
        commands,
        skipped_periods,
        wake_latency_us: wake.stats_us(),
        exec_us: exec.stats_us(),
        sched_policy: policy,
        rt_allocations,
        transport_allocations,
        send_failures,
        notes,
        can: bus.as_ref().map(|b| b.counters),
    };
    write_result(&args.out.join("controller.json"), &result)
}

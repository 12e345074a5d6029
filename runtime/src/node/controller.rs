//! The controller node: runs the controller task on the frames the plant sends.
//!
//! In realtime it wakes on its own period and phase, takes the newest frame
//! (waiting for it, when the plant woke late, until 150 us before the plant's
//! next step), processes it and publishes the damper command with its timing. A
//! controller N times slower answers every N-th frame, the ones the plant counts
//! as due. In lockstep it answers every frame as soon as it arrives.

use crate::error::{Result, RunError};
use serde::{Deserialize, Serialize};
use skyloop_controller::failsafe::ControllerInput;
use skyloop_core::channel::SensorFrame;
use skyloop_io::can::e2e::LinkCounters;
use skyloop_io::messages::{HeartbeatMsg, SensorMsg};
use skyloop_io::shm::ControllerPorts;

use super::bus::ControllerCan;
use super::link::{ControllerLink, LockstepCanController, ShmController};
use super::{write_result, NodeArgs};
use crate::alloc_count;
use crate::closed_loop::ControllerTask;
use crate::decisions::{hash_f64, ControllerDecision, DecisionLog};
use crate::rt::{self, now_ns, sleep_until, spin_until};
use crate::schedule::{Delay, Mode, Schedule, Task, Transport};
use crate::timing::{Hist, Stats};

/// How long before the plant's next step the controller gives up waiting for a late frame (ns).
const FRAME_WAIT_MARGIN_NS: u64 = 150_000;

/// What the controller node leaves in `controller.json`.
#[derive(Debug, Serialize, Deserialize, Clone)]
pub struct ControllerResult {
    /// Cycles run.
    pub cycles: u64,
    /// CPU time of the process (s).
    #[serde(default)]
    pub cpu_s: f64,
    /// Commands sent.
    pub commands: u64,
    /// Wake-ups skipped because the previous cycle ran past them.
    pub skipped_periods: u64,
    /// Wake-up latency as measured here.
    pub wake_latency_us: Stats,
    /// Execution time as measured here.
    pub exec_us: Stats,
    /// Scheduling policy used.
    pub sched_policy: rt::SchedPolicy,
    /// Allocations in the loop after start, skyloop's own.
    pub rt_allocations: u64,
    /// Allocations inside the transport (iceoryx2) in the loop.
    pub transport_allocations: u64,
    /// Sends that failed.
    pub send_failures: u64,
    /// Set-up notes.
    pub notes: Vec<String>,
    /// The CAN link's receive counters, with `transport = "can"`.
    pub can: Option<LinkCounters>,
    /// Decisions written to `controller.decisions` (one a frame processed), and those that did not fit.
    #[serde(default)]
    pub decisions: (u64, u64),
    /// The error the law's FMU returned, with the frame's cycle: the node stopped there.
    #[serde(default)]
    pub model_error: Option<String>,
    /// Every calibration it applied through XCP, at its activation: what replay applies again.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub calibrations: Vec<crate::calibrate::Applied>,
    /// Calibrations applied beyond those kept.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub calibrations_unkept: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// One activation: when it woke and how late (ns).
struct Wake {
    woke_ns: u64,
    latency_ns: i64,
    /// The due frame had not come by the period's margin: it made do with what it had.
    made_do: bool,
}

/// The pacing of the controller's loop.
trait ControllerPacing {
    /// Waits for the next activation and its frame (into `newest`); `None` ends the loop.
    fn next<L: ControllerLink>(&mut self, node: &ControllerNode<'_>, link: &mut L, newest: &mut Option<(SensorMsg, bool)>) -> Option<Wake>;
    /// After the activation: periods skipped because it ran past them.
    fn finish(&mut self) -> u64;
}

/// Own period and phase on the wall clock (the plant's pacing is
/// `pacing::Clock`; the controller's waits for its frame as well).
struct ControllerClock {
    planned_ns: u64,
    task: Task,
    ratio: u64,
}

impl ControllerPacing for ControllerClock {
    #[inline]
    fn next<L: ControllerLink>(&mut self, node: &ControllerNode<'_>, link: &mut L, newest: &mut Option<(SensorMsg, bool)>) -> Option<Wake> {
        sleep_until(self.planned_ns);
        let woke_ns = now_ns();
        // Take the newest frame; if this period's has not come yet (the plant woke
        // late, or skipped a period and runs a frame behind), wait for it until the
        // period's deadline margin, then make do.
        let until = woke_ns + self.task.period_ns.saturating_sub(self.task.phase_ns).saturating_sub(FRAME_WAIT_MARGIN_NS);
        loop {
            if let Some(m) = link.poll_sensor() {
                *newest = Some(m);
            }
            let fresh = newest.is_some_and(|m| Some(m.0.cycle) != node.last_cycle && m.0.cycle % self.ratio == 0);
            if fresh {
                return Some(Wake { woke_ns, latency_ns: woke_ns as i64 - self.planned_ns as i64, made_do: false });
            }
            if now_ns() >= until || rt::stop_requested() {
                break;
            }
            std::hint::spin_loop();
        }
        Some(Wake { woke_ns, latency_ns: woke_ns as i64 - self.planned_ns as i64, made_do: true })
    }

    #[inline]
    fn finish(&mut self) -> u64 {
        self.planned_ns += self.task.period_ns;
        let now = now_ns();
        if now <= self.planned_ns {
            return 0;
        }
        let skipped = (now - self.planned_ns) / self.task.period_ns + 1;
        self.planned_ns += skipped * self.task.period_ns;
        skipped
    }
}

/// Woken by each frame's event, in real time (`trigger = "frame"`): the
/// activation's latency is from the frame's publication to the wake-up.
struct FrameTrigger {
    ratio: u64,
}

/// How long a frame-triggered wait sleeps before it looks at run control again.
const FRAME_WAIT_SLICE_NS: u64 = 20_000_000;

/// A spinning controller looks at run control every this many polls: often
/// enough to stop within microseconds, rarely enough to cost nothing.
const STOP_LOOK_SPINS: u32 = 4096;

impl ControllerPacing for FrameTrigger {
    #[inline]
    fn next<L: ControllerLink>(&mut self, node: &ControllerNode<'_>, link: &mut L, newest: &mut Option<(SensorMsg, bool)>) -> Option<Wake> {
        loop {
            if let Some(m) = link.poll_sensor() {
                *newest = Some(m);
                if Some(m.0.cycle) != node.last_cycle && m.0.cycle % self.ratio == 0 {
                    let woke_ns = now_ns();
                    return Some(Wake { woke_ns, latency_ns: woke_ns as i64 - m.0.published_ns as i64, made_do: false });
                }
            }
            if rt::stop_requested() || node.supervisor_stopped() {
                return None;
            }
            link.wait_sensor(FRAME_WAIT_SLICE_NS);
        }
    }

    #[inline]
    fn finish(&mut self) -> u64 {
        0
    }
}

/// Every frame as soon as it arrives, a garbled one too: the plant waits for
/// the answer to each.
struct ControllerLockstep {
    spin_polls: u32,
}

impl ControllerPacing for ControllerLockstep {
    #[inline]
    fn next<L: ControllerLink>(&mut self, node: &ControllerNode<'_>, link: &mut L, newest: &mut Option<(SensorMsg, bool)>) -> Option<Wake> {
        let mut spins = 0u32;
        let polls = std::cell::Cell::new(0);
        loop {
            if let Some(m) = link.poll_sensor() {
                *newest = Some(m);
                return Some(Wake { woke_ns: now_ns(), latency_ns: 0, made_do: false });
            }
            spins = spins.wrapping_add(1);
            if spins % STOP_LOOK_SPINS == 0 && (rt::stop_requested() || node.supervisor_stopped()) {
                return None;
            }
            // Lockstep is not real time: after a short spin, leave the cores to whoever has work.
            super::pacing::lockstep_pause(&polls, self.spin_polls);
        }
    }

    fn finish(&mut self) -> u64 {
        0
    }
}

/// The controller node while it runs.
struct ControllerNode<'a> {
    schedule: &'a Schedule,
    ports: &'a ControllerPorts,
    task: ControllerTask,
    last_cycle: Option<u64>,
    wake: Hist,
    exec: Hist,
    activations: u64,
    commands: u64,
    send_failures: u64,
    watch: super::watch::SupervisorWatch<'a>,
    /// The period index since the start, skipped wake-ups counted: what
    /// `[[inject]]` cycles and a command's `task_cycle` mean.
    task_cycle: u64,
    skipped_periods: u64,
    /// Frame-triggered over shared memory: wake the plant after each command.
    sleep_on_events: bool,
    decisions: DecisionLog<ControllerDecision>,
    /// The law's FMU failed answering this frame's cycle: the loop ends.
    model_error: Option<String>,
    /// New calibrations from the XCP slave, applied before a frame is processed.
    tuner: crate::calibrate::Tuner<'a>,
}

/// Runs the controller node.
pub fn run(args: &NodeArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let Some(task) = ControllerTask::new(&schedule, schedule.controller)? else {
        return Err(RunError::Unsupported { path: schedule.path.clone(), why: "the passive car has no controller to run" });
    };
    let t = schedule.realtime.controller;
    let super::StartUp { link, mut notes, policy } = super::start_up(args, &schedule, "controller", t)?;
    let shared_cpu = super::pin_lockstep(&schedule, "controller", &mut notes);
    let ports = link.controller_ports()?;
    let run = &schedule.run;
    // The bus is open before the node says it is ready, so that no frame of the run passes it by.
    let mut bus = match run.transport {
        Transport::Can => Some(ControllerCan::open(&run.can_iface, &schedule)?),
        Transport::Shm => None,
    };
    let start_ns = if args.standalone {
        now_ns()
    } else {
        match super::wait_for_start(&ports.control, &ports.heartbeat, HeartbeatMsg::CONTROLLER)? {
            Some(t) => t,
            None => return Ok(()),
        }
    };
    // One record a frame processed, at most one an activation: in lockstep one
    // a frame; in real time one a period, and a plant that overruns stretches
    // the run, so room for twice its periods.
    let capacity = match run.mode {
        Mode::Lockstep => schedule.cycles() + 16,
        Mode::Realtime => 2 * schedule.cycles() / schedule.realtime.ratio() + 1024,
    };
    let decisions = super::decision_log(&args.out.join(crate::decisions::CONTROLLER_FILE), capacity, &mut notes);
    let mut node = ControllerNode {
        schedule: &schedule,
        ports: &ports,
        task,
        last_cycle: None,
        wake: Hist::new(),
        exec: Hist::new(),
        activations: 0,
        commands: 0,
        send_failures: 0,
        task_cycle: 0,
        skipped_periods: 0,
        watch: super::watch::SupervisorWatch::new(&ports.control, args.standalone),
        sleep_on_events: super::sleeps_on_events(&schedule),
        decisions,
        model_error: None,
        tuner: crate::calibrate::Tuner::new(&schedule, schedule.xcp.is_some().then_some(&ports.calibration)),
    };
    let ratio = schedule.realtime.ratio();
    let mut clock = ControllerClock { planned_ns: start_ns + t.phase_ns, task: t, ratio };
    sleep_until(start_ns);
    match (run.mode, bus.as_mut()) {
        (Mode::Realtime, None) if node.sleep_on_events => node.run_loop(&mut FrameTrigger { ratio }, &mut ShmController(&ports)),
        (Mode::Realtime, None) => node.run_loop(&mut clock, &mut ShmController(&ports)),
        (Mode::Realtime, Some(b)) => node.run_loop(&mut clock, b),
        (Mode::Lockstep, None) => node.run_loop(&mut ControllerLockstep { spin_polls: super::pacing::spin_polls(shared_cpu) }, &mut ShmController(&ports)),
        (Mode::Lockstep, Some(b)) => {
            let mut link = LockstepCanController { bus: b, progress: &ports.lockstep };
            node.run_loop(&mut ControllerLockstep { spin_polls: super::pacing::spin_polls(shared_cpu) }, &mut link)
        }
    }
    let (rt_allocations, transport_allocations) = alloc_count::unwatch();
    node.heartbeat(HeartbeatMsg::DONE);
    let decisions = (node.decisions.count(), node.decisions.overflow());
    let result = ControllerResult {
        cycles: node.activations,
        cpu_s: rt::cpu_time_s(),
        commands: node.commands,
        skipped_periods: node.skipped_periods,
        wake_latency_us: node.wake.stats_us(),
        exec_us: node.exec.stats_us(),
        sched_policy: policy,
        rt_allocations,
        transport_allocations,
        send_failures: node.send_failures,
        notes,
        can: bus.as_ref().map(|b| b.counters),
        decisions,
        model_error: node.model_error.clone(),
        calibrations: node.tuner.applied(),
        calibrations_unkept: node.tuner.overflow,
    };
    let flushed = node.decisions.finish();
    write_result(&args.out.join("controller.json"), &result)?;
    if let Some(why) = node.model_error {
        return Err(RunError::ModelFailed { role: "controller", why });
    }
    flushed.map(|_| ())
}

fn frame_of(m: &SensorMsg) -> SensorFrame {
    SensorFrame { time_s: m.time_s, values: m.values, valid: m.valid }
}

/// A digest of everything a controller input holds.
#[inline]
pub fn input_hash(i: &ControllerInput) -> u64 {
    use skyloop_core::channel::CHANNELS;
    let mut all = [0.0; CHANNELS + 5];
    all[..CHANNELS].copy_from_slice(&i.frame.values);
    all[CHANNELS..].copy_from_slice(&[i.frame.time_s, i.frame.valid as f64, i.alive_counter as f64, i.fresh as u8 as f64, i.link_ok as u8 as f64]);
    hash_f64(&all)
}

impl ControllerNode<'_> {
    /// The loop: until the supervisor or a signal stops it.
    fn run_loop<P: ControllerPacing, L: ControllerLink>(&mut self, pacing: &mut P, link: &mut L) {
        alloc_count::watch();
        self.watch.reset();
        let mut newest: Option<(SensorMsg, bool)> = None;
        while !rt::stop_requested() && !self.supervisor_stopped() && self.model_error.is_none() {
            let Some(wake) = pacing.next(self, link, &mut newest) else {
                break;
            };
            if self.schedule.realtime.controller_kill_at.is_some_and(|k| self.task_cycle >= k) {
                // `[[inject]] kind = "kill"`: die as a crashed ECU process does, without a word.
                // SAFETY: raising a signal at the calling process is always sound.
                unsafe { libc::raise(libc::SIGKILL) };
            }
            if let Some((m, link_ok)) = newest {
                // Not fresh: no new frame came (realtime), or the link garbled the
                // new one so that it still names the last cycle (CAN): the last
                // values again, as a time-triggered ECU does.
                let fresh = Some(m.cycle) != self.last_cycle;
                self.answer(&m, link_ok, fresh, &wake, link);
                link.done_with_frame();
            }
            self.wake.record_ns(wake.latency_ns);
            if self.activations % super::HEARTBEAT_EVERY == 0 {
                self.heartbeat(HeartbeatMsg::RUNNING);
            }
            self.activations += 1;
            self.task_cycle += 1;
            let skipped = pacing.finish();
            self.task_cycle += skipped;
            self.skipped_periods += skipped;

        }
    }

    /// Processes frame `m` and sends the command that answers it.
    #[inline]
    fn answer<L: ControllerLink>(&mut self, m: &SensorMsg, link_ok: bool, fresh: bool, wake: &Wake, link: &mut L) {
        let input = ControllerInput { frame: frame_of(m), alive_counter: m.alive_counter, fresh, link_ok: link_ok || !fresh };
        // A calibration takes effect here, at the period's boundary, before the frame.
        self.tuner.poll(&mut self.task, self.task_cycle, m.cycle);
        let cmd = self.task.process(&input);
        if let Some(e) = self.task.fault() {
            // No command answers this frame: the plant's fail-safe, or lockstep's stop, follows.
            self.model_error = Some(format!("cycle {}: {e}", m.cycle));
            return;
        }
        self.last_cycle = Some(m.cycle);
        // Written before the command goes out: a command the plant takes up is always on record.
        self.decisions.push(&ControllerDecision {
            task_cycle: self.task_cycle,
            frame_cycle: m.cycle,
            input_hash: input_hash(&input),
            command_hash: hash_f64(&cmd.current_cmd_a),
            fresh,
            link_ok,
            made_do: wake.made_do,
            wire_counter: link.next_wire_counter(),
            arrival: link.arrivals().min(u32::MAX as u64) as u32,
        });
        let extra = Delay::at(&self.schedule.realtime.controller_delays, self.task_cycle);
        if extra > 0 {
            spin_until(now_ns() + extra);
        }
        let exec_ns = now_ns() - wake.woke_ns;
        let mut msg = super::command_msg(&cmd, m, self.task_cycle, now_ns(), wake.latency_ns, exec_ns);
        msg.calibration = self.tuner.seq();
        if link.send_command(&msg) {
            if self.sleep_on_events {
                link.notify_command();
            }
            self.commands += 1;
        } else {
            self.send_failures += 1;
        }
        self.exec.record_ns(exec_ns as i64);
    }

    #[inline]
    fn heartbeat(&self, state: u32) {
        super::heartbeat(&self.ports.heartbeat, HeartbeatMsg::CONTROLLER, state, self.activations, self.wake.p99_us(), 0);
    }

    #[inline]
    fn supervisor_stopped(&self) -> bool {
        self.watch.check().is_some()
    }
}

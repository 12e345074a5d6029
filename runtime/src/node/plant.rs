//! The plant node: steps the plant task at 1 kHz, publishes sensor frames,
//! takes up damper commands, measures every cycle and records it.
//!
//! Each cycle k: wait for its start (the clock's absolute wake-up, or at once in
//! lockstep), take up a command that came in after the last watch, choose the
//! command acting in this step ([`CommandSlot`]), step the plant, publish the
//! frame, then watch for the command that answers it until just before the next
//! wake-up (in lockstep: until it comes). The end-to-end latency of a command is
//! the moment it is taken up minus its frame's publication time.

use crate::error::{Result, RunError};
use serde::{Deserialize, Serialize};
use skyloop_core::channel::SensorFrame;
use skyloop_io::can::e2e::LinkCounters;
use skyloop_io::messages::{CommandMsg, HeartbeatMsg, SensorMsg};
use skyloop_io::record::{CycleRecord, Recorder, SensorFrameMsg, TakeUp as TakeUpRecord};
use skyloop_io::topics::us;
use skyloop_io::shm::PlantPorts;

use super::bus::PlantCan;
use super::link::{Answerer, InProcess, LockstepCan, PlantLink, ShmPlant};
use super::pacing::{Clock, Lockstep, PlantPacing, StopReason, LONG_WAIT_LOOK_NS};
use super::watch::SupervisorWatch;
use super::{write_result, Event, NodeArgs};
use crate::alloc_count;
use crate::closed_loop::{Applied, CommandSlot, Keep, PlantTask, SlotEvent, TakeUp, Trace};
use crate::decisions::{command_tag, hash_f64, DecisionLog, PlantDecision};
use crate::ride::Ride;
use crate::rt::{self, now_ns, sleep_until, spin_until};
use crate::schedule::{ControllerKind, Delay, Mode, RecordMode, Schedule, Transport};
use crate::timing::{Hist, Stats};

/// What the plant node leaves in `plant.json`.
#[derive(Debug, Serialize, Deserialize, Clone, Default)]
pub struct PlantResult {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles planned.
    pub cycles_planned: u64,
    /// The controller kind.
    pub controller: String,
    /// Ride figures.
    pub ride: Ride,
    /// Wake-up latency.
    pub wake_latency_us: Stats,
    /// End-to-end latency.
    pub e2e_latency_us: Stats,
    /// Plant execution time.
    pub exec_plant_us: Stats,
    /// Controller execution time, as reported with its commands.
    pub exec_controller_us: Stats,
    /// Controller wake-up latency, as reported with its commands.
    pub controller_wake_latency_us: Stats,
    /// Age of the applied command (cycles).
    pub command_age_cycles: Stats,
    /// Cycles whose work overran the period.
    pub overruns: u64,
    /// Cycles whose command did not arrive in time.
    pub deadline_misses: u64,
    /// Commands refused because they answer no frame the plant sent.
    pub unmatched_commands: u64,
    /// Scheduling policy used.
    pub sched_policy: rt::SchedPolicy,
    /// Allocations in the loop after start, skyloop's own.
    pub rt_allocations: u64,
    /// Allocations inside the transport (iceoryx2) in the loop.
    pub transport_allocations: u64,
    /// MCAP records written.
    pub records_written: u64,
    /// Of those, the records in complete chunks (all of them unless the recording failed).
    #[serde(default)]
    pub records_kept: u64,
    /// Why the recording failed, in the OS's words, naming the file.
    #[serde(default)]
    pub record_error: Option<String>,
    /// Records dropped.
    pub records_dropped: u64,
    /// Records sent to live viewers.
    #[serde(default)]
    pub live_sent: u64,
    /// Take-ups beyond what one cycle's record holds.
    pub take_ups_unrecorded: u64,
    /// Cycles with the plant's fail-safe engaged.
    pub plant_failsafe_cycles: u64,
    /// Cycles with the controller's fail-safe engaged.
    pub controller_failsafe_cycles: u64,
    /// What happened.
    pub events: Vec<Event>,
    /// Monotonic clock when the first cycle began and the last ended (ns), for
    /// the supervisor's start-up and shutdown times.
    #[serde(default)]
    pub loop_started_ns: u64,
    /// See `loop_started_ns`.
    #[serde(default)]
    pub loop_ended_ns: u64,
    /// Set-up notes (policy, locking).
    pub notes: Vec<String>,
    /// Why the run ended early, if it did.
    pub stopped_early: Option<String>,
    /// The cycle and the state that went non-finite, if one did.
    pub non_finite: Option<String>,
    /// The error the plant's FMU returned, with its cycle: the run stopped there.
    #[serde(default)]
    pub model_error: Option<String>,
    /// Wall time of the loop (s).
    pub loop_wall_s: f64,
    /// CPU time of the whole process, recorder included (s): over `loop_wall_s`, its CPU share.
    #[serde(default)]
    pub cpu_s: f64,
    /// The CAN link's receive counters, with `transport = "can"`.
    pub can: Option<LinkCounters>,
    /// Why a lockstep run had to stop: it could not go on without changing its result.
    #[serde(default)]
    pub lockstep_abort: Option<String>,
    /// Decisions written to `plant.decisions` (one a cycle), and those that did not fit.
    #[serde(default)]
    pub decisions: (u64, u64),
    /// What the XCP slave did, where there was one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub xcp: Option<crate::calibrate::XcpSummary>,
}

/// Records the queue to the recorder holds in real time: 32 s at 1 kHz, for a
/// writer that stalls on a slow disk.
const RECORD_QUEUE: usize = 1 << 15;

/// Records it holds in lockstep, where the loop waits for the writer and loses
/// nothing: 2 s, so that a short run does not first touch 32 MB of queue.
const LOCKSTEP_RECORD_QUEUE: usize = 1 << 11;

/// Room for events in the loop; later ones are dropped.
const MAX_EVENTS: usize = 256;

/// A standalone plant (no supervisor) starts this far ahead of its set-up.
const STANDALONE_LEAD_NS: u64 = 10_000_000;

/// How the loop ended.
struct LoopEnd {
    /// Cycles run.
    cycles: u64,
    /// Why it stopped before its last cycle, if it did.
    stopped: Option<StopReason>,
    /// Overruns of the pacing.
    overruns: u64,
}

/// What the node knows of its loop besides the loop's own figures.
struct LoopFacts {
    sched_policy: rt::SchedPolicy,
    notes: Vec<String>,
    /// skyloop's own allocations in the loop, and the transport's.
    allocations: (u64, u64),
    loop_started_ns: u64,
    loop_ended_ns: u64,
    /// The process's CPU time when the loop ended (s).
    cpu_s: f64,
    can: Option<LinkCounters>,
}

/// The loop's figures.
#[derive(Default)]
struct Figures {
    wake: Hist,
    e2e: Hist,
    exec: Hist,
    controller_exec: Hist,
    controller_wake: Hist,
    age: Hist,
    misses: u64,
    unmatched: u64,
    take_ups_unrecorded: u64,
    plant_failsafe_cycles: u64,
    controller_failsafe_cycles: u64,
}

/// The plant's loop while it runs: in the plant node, or in one process
/// with the controller answering through [`InProcess`] (`skyloop simulate`).
struct PlantNode<'a> {
    schedule: &'a Schedule,
    /// None in one process: no supervisor to tell.
    ports: Option<&'a PlantPorts>,
    task: PlantTask,
    slot: CommandSlot,
    recorder: Recorder,
    with_controller: bool,
    ratio: u64,
    applied: Applied,
    last_sent: Option<u64>,
    figures: Figures,
    events: Vec<(u64, f64, SlotEvent)>,
    watch: SupervisorWatch<'a>,
    sleep_on_events: bool,
    decisions: DecisionLog<PlantDecision>,
    /// The command latched since the last choice: its tag and the frame it answers.
    taken: Option<(u64, u64)>,
    bad_decided: u64,
}

/// Runs the plant node.
pub fn run(args: &NodeArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let kind = schedule.controller;
    if schedule.ideal_sensors && kind != ControllerKind::Passive {
        return Err(RunError::Unsupported {
            path: schedule.path.clone(),
            why: "sensors.ideal needs the plant's true state in the controller; use `skyloop simulate`",
        });
    }
    let super::StartUp { link, mut notes, policy } = super::start_up(args, &schedule, "plant", schedule.realtime.plant)?;
    let ports = link.plant_ports()?;
    let run = &schedule.run;
    let with_controller = kind != ControllerKind::Passive;
    let mut bus = match (run.transport, with_controller) {
        (Transport::Can, true) => Some(PlantCan::open(&run.can_iface, &schedule)?),
        _ => None,
    };
    let cycles = schedule.cycles();
    let recorder = match schedule.record.mode {
        RecordMode::Off => Recorder::off(),
        _ => {
            // The live view's server starts before the loop, in its own threads, fed by the recorder's.
            let live = match &schedule.live {
                Some(o) => Some(skyloop_io::live::Live::start(o, &schedule.name).map_err(|e| RunError::Live(e.to_string()))?),
                None => None,
            };
            // So does the XCP slave's.
            let xcp = crate::calibrate::start_slave(&schedule, &args.run_id)?;
            let queue = (cycles as usize + 64).min(if run.mode == Mode::Lockstep { LOCKSTEP_RECORD_QUEUE } else { RECORD_QUEUE });
            let taps = skyloop_io::record::Taps { live, xcp };
            Recorder::start_with_taps(&args.out.join("run.mcap"), queue, &schedule.name, schedule.realtime.logger_period_ns, schedule.record.options, taps)?
        }
    };
    let decisions = super::decision_log(&args.out.join(crate::decisions::PLANT_FILE), cycles, &mut notes);
    let watch = SupervisorWatch::new(&ports.control, args.standalone);
    let mut node = PlantNode::new(&schedule, Some(&ports), watch, kind, Keep::Figures, recorder, decisions)?;
    // After the recorder's thread started, so that it keeps the other CPUs.
    let shared_cpu = super::pin_lockstep(&schedule, "plant", &mut notes);

    let start_ns = if args.standalone {
        now_ns() + STANDALONE_LEAD_NS
    } else {
        match super::wait_for_start(&ports.control, &ports.heartbeat, HeartbeatMsg::PLANT)? {
            Some(t) => t,
            None => return Err(RunError::StoppedBeforeStart),
        }
    };
    sleep_until(start_ns);
    let loop_started_ns = now_ns();
    let rt = &schedule.realtime;
    let pace = run.lockstep_period_ns(rt.plant.period_ns);
    let end = match (run.mode, bus.as_mut()) {
        (Mode::Realtime, None) => node.run_loop(&mut Clock::new(start_ns, rt.plant.period_ns, rt.overrun), &mut ShmPlant(&ports), cycles),
        (Mode::Realtime, Some(b)) => node.run_loop(&mut Clock::new(start_ns, rt.plant.period_ns, rt.overrun), b, cycles),
        (Mode::Lockstep, None) => node.run_loop(&mut Lockstep::new(shared_cpu, run.lockstep_silence_ns()).paced(pace), &mut ShmPlant(&ports), cycles),
        (Mode::Lockstep, Some(b)) => {
            let mut link = LockstepCan { bus: b, progress: &ports.lockstep, seen: Default::default() };
            node.run_loop(&mut Lockstep::new(shared_cpu, run.lockstep_silence_ns()).paced(pace), &mut link, cycles)
        }
    };
    let allocations = alloc_count::unwatch();
    let loop_ended_ns = now_ns();
    node.heartbeat(HeartbeatMsg::DONE, end.cycles);
    if allocations.0 > 0 {
        notes.push(format!("{} allocations in the real-time loop", allocations.0));
    }
    let facts = LoopFacts { sched_policy: policy, notes, allocations, loop_started_ns, loop_ended_ns, cpu_s: rt::cpu_time_s(), can: bus.as_ref().map(|b| b.counters) };
    let Ended { result, record_error, .. } = node.finish(end, facts);
    write_result(&args.out.join("plant.json"), &result)?;
    match record_error {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// What the loop leaves when it ends.
pub(crate) struct Ended {
    /// The node's result.
    pub result: PlantResult,
    /// Why the recording failed, if it did.
    pub record_error: Option<skyloop_io::record::RecordError>,
    /// Every cycle's signals, when kept.
    pub trace: Option<Trace>,
    /// Where the state went non-finite: cycle, field, value.
    pub non_finite: Option<(u64, &'static str, f64)>,
}

/// The same loop in one process (`skyloop simulate`): no clock, no
/// recording, the controller `answerer` called as each frame goes out. What
/// it ends with, and the link (its failure, and the controller task).
pub(crate) fn in_process<'a>(schedule: &Schedule, kind: ControllerKind, answerer: Answerer<'a>) -> Result<(Ended, InProcess<'a>)> {
    let mut link = InProcess::new(answerer, schedule.ideal_sensors);
    let decisions = DecisionLog::none(std::path::Path::new(""));
    let mut node = PlantNode::new(schedule, None, SupervisorWatch::none(), kind, Keep::Trace, Recorder::off(), decisions)?;
    let started = now_ns();
    let end = node.run_loop(&mut Lockstep::in_process(), &mut link, schedule.cycles());
    alloc_count::unwatch();
    let facts = LoopFacts { sched_policy: rt::SchedPolicy::default(), notes: Vec::new(), allocations: (0, 0), loop_started_ns: started, loop_ended_ns: now_ns(), cpu_s: 0.0, can: None };
    Ok((node.finish(end, facts), link))
}

fn sensor_msg(cycle: u64, frame: &SensorFrame) -> SensorMsg {
    SensorMsg { cycle, published_ns: 0, time_s: frame.time_s, values: frame.values, valid: frame.valid, alive_counter: cycle as u8, reserved: [0; 3] }
}

impl<'a> PlantNode<'a> {
    fn new(schedule: &'a Schedule, ports: Option<&'a PlantPorts>, watch: SupervisorWatch<'a>, kind: ControllerKind, keep: Keep, recorder: Recorder, decisions: DecisionLog<PlantDecision>) -> Result<Self> {
        let rt = &schedule.realtime;
        let task = PlantTask::new(schedule, kind, keep)?;
        let slot = CommandSlot::new(
            rt.ratio(),
            rt.command_timeout_cycles as u64,
            schedule.controller_params.failsafe.recover_cycles as u64,
            task.passive_current_a(),
        );
        Ok(PlantNode {
            schedule,
            ports,
            applied: slot.passive(),
            task,
            slot,
            recorder,
            with_controller: kind != ControllerKind::Passive,
            ratio: rt.ratio(),
            last_sent: None,
            figures: Figures::default(),
            events: Vec::with_capacity(MAX_EVENTS),
            watch,
            sleep_on_events: super::sleeps_on_events(schedule),
            decisions,
            taken: None,
            bad_decided: 0,
        })
    }

    /// The loop: cycles until `cycles`, a stop, or the overrun policy ends it.
    fn run_loop<P: PlantPacing, L: PlantLink>(&mut self, pacing: &mut P, link: &mut L, cycles: u64) -> LoopEnd {
        alloc_count::watch();
        self.watch.reset();
        let mut k = 0;
        let mut stopped = None;
        while k < cycles {
            if rt::stop_requested() {
                stopped = Some(if rt::parent_gone() { StopReason::SupervisorDied } else { StopReason::Signal });
                break;
            }
            if self.recorder.failed() {
                stopped = Some(StopReason::Recorder);
                break;
            }
            let (woke, wake_ns) = pacing.start();
            let mut rec = CycleRecord::at(k, woke, wake_ns);
            let mut decision = PlantDecision::empty();
            if self.with_controller {
                // A command that came in after the last watch ended is taken up now.
                if let Some(c) = link.poll_command() {
                    self.take_up(c, woke, &mut rec);
                }
                if k > 0 {
                    self.choose(k, link.bad_frames(), &mut rec, &mut decision);
                }
            }
            let frame = self.task.step(self.applied.current_a);
            if self.decisions.keeps() {
                decision.applied_hash = hash_f64(&self.applied.current_a);
                decision.state_hash = self.task.state_hash();
            }
            if self.task.fault().is_some() {
                // The FMU's step failed: its outputs are the last good ones; nothing more is stepped.
                self.fill_record(&mut rec, &frame, 0);
                pacing.record(&self.recorder, rec);
                self.decisions.push(&decision);
                stopped = Some(StopReason::ModelFailed(k));
                k += 1;
                break;
            }
            if !self.task.is_finite() {
                // Nothing after a NaN means anything: stop at once, the bad cycle recorded.
                let mut rec = rec;
                self.fill_record(&mut rec, &frame, 0);
                pacing.record(&self.recorder, rec);
                decision.flags |= PlantDecision::NON_FINITE;
                self.decisions.push(&decision);
                stopped = Some(StopReason::NonFinite(k));
                k += 1;
                break;
            }
            let exec_ns = self.publish(k, &frame, pacing, link, woke);
            self.figures.wake.record_ns(wake_ns);
            self.decisions.push(&decision);
            if link.peer_failed() {
                // In one process the controller's law failed on this frame: nothing answers it.
                self.fill_record(&mut rec, &frame, exec_ns);
                pacing.record(&self.recorder, rec);
                stopped = Some(StopReason::ControllerFailed(k));
                k += 1;
                break;
            }
            if self.with_controller && k % self.ratio == 0 {
                if let Some(why) = self.watch(k, pacing, link, &mut rec) {
                    self.fill_record(&mut rec, &frame, exec_ns);
                    pacing.record(&self.recorder, rec);
                    stopped = Some(why);
                    k += 1;
                    break;
                }
            }
            self.fill_record(&mut rec, &frame, exec_ns);
            pacing.record(&self.recorder, rec);
            k += 1;
            if (k - 1) % super::HEARTBEAT_EVERY == 0 {
                self.heartbeat(HeartbeatMsg::RUNNING, k - 1);
                if let Some(why) = self.watch.check() {
                    stopped = Some(why);
                    break;
                }
            }
            let overruns = pacing.overruns();
            let why = pacing.finish_cycle();
            let (overran, skipped) = (pacing.overruns() > overruns, pacing.skipped_last());
            if overran || skipped > 0 {
                self.decisions.amend_last(|d| {
                    d.flags |= if overran { PlantDecision::OVERRUN } else { 0 };
                    d.skipped_periods = skipped;
                });
            }
            if let Some(why) = why {
                stopped = Some(why);
                break;
            }
        }
        LoopEnd { cycles: k, stopped, overruns: pacing.overruns() }
    }

    /// Chooses the command acting in step k and counts what the choice found.
    #[inline]
    fn choose(&mut self, k: u64, bad_frames: u64, rec: &mut CycleRecord, d: &mut PlantDecision) {
        let a = self.slot.select(k, bad_frames);
        if let Some((tag, answers)) = self.taken.take() {
            (d.taken_tag, d.taken_answers) = (tag, answers);
        }
        if bad_frames > self.bad_decided {
            self.bad_decided = bad_frames;
            d.flags |= PlantDecision::BAD_FRAMES;
        }
        d.flags |= if a.deadline_miss { PlantDecision::DEADLINE_MISS } else { 0 } | if a.plant_failsafe { PlantDecision::PLANT_FAILSAFE } else { 0 };
        let f = &mut self.figures;
        if a.deadline_miss {
            f.misses += 1;
            rec.timing.deadline_miss = true;
        }
        for e in a.events.into_iter().flatten() {
            self.note(k, e);
        }
        let f = &mut self.figures;
        if let Some((cycle, age)) = a.command {
            f.age.record_count(age);
            rec.timing.command_age_cycles = age;
            rec.command.answers_cycle = Some(cycle);
            rec.command.controller_failsafe = a.controller_failsafe;
            f.controller_failsafe_cycles += (a.controller_failsafe != 0) as u64;
        }
        f.plant_failsafe_cycles += a.plant_failsafe as u64;
        self.applied = a;
    }

    /// Publishes frame k (after any injected delay); returns the cycle's execution time.
    #[inline]
    fn publish<P: PlantPacing, L: PlantLink>(&mut self, k: u64, frame: &SensorFrame, pacing: &P, link: &mut L, woke: u64) -> u64 {
        let extra = Delay::at(&self.schedule.realtime.plant_delays, k);
        if extra > 0 && pacing.injects_delays() {
            spin_until(now_ns() + extra);
        }
        if link.wants_truth() {
            link.take_truth(self.task.ideal_estimate());
        }
        let mut msg = sensor_msg(k, frame);
        msg.published_ns = now_ns();
        link.send_sensor(k, &msg);
        if self.sleep_on_events {
            link.notify_frame();
        }
        self.last_sent = Some(k);
        let exec_ns = now_ns() - woke;
        self.figures.exec.record_ns(exec_ns as i64);
        exec_ns
    }

    /// Watches for the answer to frame k until the pacing's deadline: in real
    /// time until just before the next step, in lockstep until every message
    /// the link expects for it is in (however long that takes, looking at run
    /// control and saying it is alive meanwhile). A reason when the run must stop.
    #[inline]
    fn watch<P: PlantPacing, L: PlantLink>(&mut self, k: u64, pacing: &mut P, link: &mut L, rec: &mut CycleRecord) -> Option<StopReason> {
        let all = pacing.waits_for_all();
        let started = now_ns();
        let deadline = pacing.watch_deadline(started);
        let mut next_look = started + LONG_WAIT_LOOK_NS;
        loop {
            if let Some(c) = link.poll_command() {
                self.take_up(c, now_ns(), rec);
            }
            let answered = self.slot.latched().is_some_and(|l| l.cycle >= k);
            let done = if all { link.lockstep_done(answered) } else { answered };
            if done {
                return None;
            }
            let now = now_ns();
            if now >= deadline {
                return pacing.deadline_passed(now - started);
            }
            if rt::stop_requested() {
                return None;
            }
            if now >= next_look {
                // A long wait (lockstep, a stopped peer): alive to the supervisor, and stoppable.
                next_look = now + LONG_WAIT_LOOK_NS;
                self.heartbeat(HeartbeatMsg::RUNNING, k);
                if let Some(why) = self.watch.check() {
                    return Some(why);
                }
            }
            if self.sleep_on_events {
                // A frame-triggered controller says when it has answered: sleep till then.
                link.wait_command(deadline);
            } else {
                pacing.pause();
            }
        }
    }

    /// Latches a command and records its timing.
    #[inline]
    fn take_up(&mut self, c: CommandMsg, t_ns: u64, rec: &mut CycleRecord) {
        match self.slot.take_up(c, self.last_sent) {
            TakeUp::Repeated => return,
            TakeUp::Unmatched => {
                self.figures.unmatched += 1;
                return;
            }
            TakeUp::Taken => self.taken = Some((command_tag(&c), c.cycle)),
        }
        let f = &mut self.figures;
        let lat = t_ns as i64 - c.sensor_published_ns as i64;
        // A CAN command carries neither its task cycle nor the controller's timing.
        let from_controller = c.task_cycle != CommandMsg::NO_TASK_CYCLE;
        f.e2e.record_ns(lat);
        if from_controller {
            f.controller_exec.record_ns(c.exec_ns as i64);
            f.controller_wake.record_ns(c.wake_latency_ns);
        }
        let noted = rec.add_take_up(TakeUpRecord {
            taken_up_ns: t_ns,
            answers_cycle: c.cycle,
            task_cycle: from_controller.then_some(c.task_cycle),
            e2e_latency_us: us(lat),
            controller_exec_us: from_controller.then(|| us(c.exec_ns as i64)),
            controller_wake_latency_us: from_controller.then(|| us(c.wake_latency_ns)),
            current_cmd_a: c.current_cmd_a,
            controller_failsafe: c.failsafe,
            calibration: c.calibration,
            ..TakeUpRecord::default()
        });
        f.take_ups_unrecorded += !noted as u64;
    }

    #[inline]
    fn fill_record(&self, r: &mut CycleRecord, frame: &SensorFrame, exec_ns: u64) {
        let s = self.task.state();
        let o = &s.out;
        let p = &mut r.state;
        (p.heave_m, p.heave_rate_mps, p.pitch_rad, p.pitch_rate_radps) = (s.heave_m, s.heave_rate_mps, s.pitch_rad, s.pitch_rate_radps);
        (p.roll_rad, p.roll_rate_radps, p.yaw_rate_radps) = (s.roll_rad, s.roll_rate_radps, s.yaw_rate_radps);
        (p.heave_accel_mps2, p.pitch_accel_radps2, p.roll_accel_radps2, p.lateral_accel_mps2) =
            (o.heave_accel_mps2, o.pitch_accel_radps2, o.roll_accel_radps2, o.lateral_accel_mps2);
        p.wheel_m = s.wheel_m;
        p.deflection_m = o.deflection_m;
        p.damper_force_n = o.damper_force_n;
        p.tyre_force_n = o.tyre_force_n;
        p.current_eff_a = o.current_eff_a;
        r.sensors = SensorFrameMsg::of(r.state.cycle, s.time_s, &frame.values, frame.valid);
        r.command.current_cmd_a = self.applied.current_a;
        r.command.plant_failsafe = self.applied.plant_failsafe;
        r.timing.exec_us = us(exec_ns as i64);
        r.set_time(s.time_s);
    }

    #[inline]
    fn note(&mut self, cycle: u64, h: SlotEvent) {
        if self.events.len() < MAX_EVENTS {
            self.events.push((cycle, self.task.state().time_s, h));
        }
    }

    #[inline]
    fn heartbeat(&self, state: u32, cycle: u64) {
        let Some(ports) = self.ports else { return };
        super::heartbeat(&ports.heartbeat, HeartbeatMsg::PLANT, state, cycle, self.figures.wake.p99_us(), self.figures.misses);
    }

    /// Ends the node: the recording closed, the figures and events as its result.
    fn finish(self, end: LoopEnd, facts: LoopFacts) -> Ended {
        let LoopEnd { cycles, stopped, overruns } = end;
        let LoopFacts { sched_policy, mut notes, allocations, loop_started_ns, loop_ended_ns, cpu_s, can } = facts;
        let (stats, record_error, xcp) = self.recorder.finish_all();
        let decisions = (self.decisions.count(), self.decisions.overflow());
        if let Err(e) = self.decisions.finish() {
            notes.push(format!("decisions: {e}"));
        }
        if let Some(e) = &record_error {
            notes.push(format!("recording failed: {e}"));
        }
        let passive_a = self.task.passive_current_a();
        let mut events: Vec<Event> = self.events.iter().map(|&(cycle, time_s, h)| Event { cycle, time_s, what: describe_slot_event(h, passive_a) }).collect();
        let last_time_s = self.task.state().time_s;
        if let Some(why) = stopped {
            events.push(Event { cycle: cycles, time_s: last_time_s, what: why.describe() });
        }
        let non_finite_at = match stopped {
            Some(StopReason::NonFinite(k)) => self.task.non_finite_field().map(|(field, v)| (k, field, v)),
            _ => None,
        };
        let non_finite = non_finite_at.map(|(k, field, v)| format!("cycle {k}: {field} = {v}"));
        let model_error = match stopped {
            Some(StopReason::ModelFailed(k)) => self.task.fault().map(|e| format!("cycle {k}: {e}")),
            _ => None,
        };
        let f = self.figures;
        let outcome = self.task.finish();
        let result = PlantResult {
            cycles,
            cycles_planned: self.schedule.cycles(),
            controller: self.schedule.controller.name().into(),
            ride: outcome.ride,
            wake_latency_us: f.wake.stats_us(),
            e2e_latency_us: f.e2e.stats_us(),
            exec_plant_us: f.exec.stats_us(),
            exec_controller_us: f.controller_exec.stats_us(),
            controller_wake_latency_us: f.controller_wake.stats_us(),
            command_age_cycles: f.age.stats_scaled(1.0),
            overruns,
            deadline_misses: f.misses,
            // On CAN the link refuses them before the slot sees them: both count.
            unmatched_commands: f.unmatched + can.map_or(0, |c| c.unmatched),
            sched_policy,
            rt_allocations: allocations.0,
            transport_allocations: allocations.1,
            records_written: stats.written,
            records_kept: stats.kept,
            record_error: record_error.as_ref().map(|e| e.to_string()),
            records_dropped: stats.dropped,
            live_sent: stats.live_sent,
            take_ups_unrecorded: f.take_ups_unrecorded,
            plant_failsafe_cycles: f.plant_failsafe_cycles,
            controller_failsafe_cycles: f.controller_failsafe_cycles,
            events,
            loop_started_ns,
            loop_ended_ns,
            notes,
            stopped_early: stopped.map(StopReason::describe),
            non_finite,
            model_error,
            loop_wall_s: loop_ended_ns.saturating_sub(loop_started_ns) as f64 * 1e-9,
            cpu_s,
            can,
            lockstep_abort: match stopped {
                Some(why @ StopReason::ControllerSilent(_)) => Some(why.describe()),
                _ => None,
            },
            decisions,
            xcp: xcp.as_ref().map(crate::calibrate::XcpSummary::of),
        };
        Ended { result, record_error, trace: outcome.trace, non_finite: non_finite_at }
    }
}

/// A slot event as the run's events say it (worded after the loop, which only notes it).
fn describe_slot_event(e: SlotEvent, passive_a: f64) -> String {
    match e {
        SlotEvent::Silent(n) => format!("no command for {n} cycles: controller silent, passive current {passive_a} A"),
        SlotEvent::Resumed => "commands again: control resumed".to_string(),
        SlotEvent::LinkFault => format!("a command frame failed its E2E check: passive current {passive_a} A"),
        SlotEvent::LinkClean => "command frames clean again".to_string(),
    }
}

//! The plant's loop: steps the plant task at 1 kHz, publishes sensor frames,
//! takes up damper commands, measures every cycle and records it. The plant
//! node runs it against the controller node; `skyloop simulate` in one process.
//!
//! Each cycle k: wait for its start (the clock's absolute wake-up, or at once in
//! lockstep), take up a command that came in after the last watch, choose the
//! command acting in this step ([`CommandSlot`]), step the plant, publish the
//! frame, then watch for the command that answers it until just before the next
//! wake-up (in lockstep: until it comes). The end-to-end latency of a command is
//! the moment it is taken up minus its frame's publication time.

use crate::error::Result;
use serde::{Deserialize, Serialize};
use skyloop_core::channel::SensorFrame;
use skyloop_io::can::e2e::LinkCounters;
use skyloop_io::messages::{CommandMsg, HeartbeatMsg, SensorMsg};
use skyloop_io::record::{
    CycleRecord, Recorder, SensorFrameMsg, StimulusMsg, TakeUp as TakeUpRecord,
};
use skyloop_io::topics::us;

use super::clock::Clock;
use super::control::{RunControl, HEARTBEAT_EVERY};
use super::link::PlantLink;
use super::pacing::{PlantPacing, StopReason, LONG_WAIT_LOOK_NS};
use super::{Applied, CommandSlot, Event, Keep, PlantTask, SlotEvent, TakeUpOutcome, Trace};
use crate::alloc_count;
use crate::decisions::{
    command_tag, hash_f64, DecisionLog, PlantDecision, PlantTiming, TakenCommand,
};
use crate::ride::Ride;
use crate::rt;
use crate::timing::{Hist, Stats};
use skyloop_schedule::{ControllerKind, Delay, Schedule};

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
    /// Plant execution time: from its wake-up to its frame ready to publish.
    pub exec_plant_us: Stats,
    /// From the cycle's planned start to its frame's publication.
    #[serde(default)]
    pub frame_latency_us: Stats,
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
    /// What each message of an ECU's own bus did (`[can] dbc`), by name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub can_messages:
        Option<std::collections::BTreeMap<String, skyloop_io::can::bench::MessageCounts>>,
    /// What XCP did to the residual bus of an ECU's own bus.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_changes: Option<crate::calibrate::residual::ResidualChanges>,
    /// CAN frames the plant sent and received that the recording holds on `/can/frames`.
    #[serde(default)]
    pub can_frames_recorded: u64,
    /// CAN frames the plant sent and received that the recording could not take (its queue full).
    #[serde(default)]
    pub can_frames_dropped: u64,
    /// Why a lockstep run had to stop: it could not go on without changing its result.
    #[serde(default)]
    pub lockstep_abort: Option<String>,
    /// Decisions written to `plant.decisions` (one a cycle), and those that did not fit.
    #[serde(default)]
    pub decisions: crate::decisions::DecisionCount,
    /// What the XCP slave did, where there was one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub xcp: Option<crate::calibrate::XcpSummary>,
}

/// Room for events in the loop; later ones are dropped.
const MAX_EVENTS: usize = 256;

/// How the loop ended.
pub(crate) struct LoopEnd {
    /// Cycles run.
    pub cycles: u64,
    /// Why it stopped before its last cycle, if it did.
    pub stopped: Option<StopReason>,
    /// Overruns of the pacing.
    pub overruns: u64,
}

/// How one cycle of the loop ended.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CycleEnd {
    /// Whether the cycle ran (a stop asked for before it did not).
    pub ran: bool,
    /// Why the loop must stop after it, if it must.
    pub stop: Option<StopReason>,
}

/// What the node knows of its loop besides the loop's own figures.
pub(crate) struct LoopFacts {
    pub sched_policy: rt::SchedPolicy,
    pub notes: Vec<String>,
    /// skyloop's own allocations in the loop, and the transport's.
    pub allocations: (u64, u64),
    pub loop_started_ns: u64,
    pub loop_ended_ns: u64,
    /// The process's CPU time when the loop ended (s).
    pub cpu_s: f64,
    pub can: Option<LinkCounters>,
    pub can_messages:
        Option<std::collections::BTreeMap<String, skyloop_io::can::bench::MessageCounts>>,
    /// CAN frames the frame tap dropped, its queue full.
    pub can_frames_dropped: u64,
    pub residual_changes: Option<crate::calibrate::residual::ResidualChanges>,
}

/// The loop's figures.
#[derive(Default)]
struct Figures {
    wake: Hist,
    frame_latency: Hist,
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
pub(crate) struct PlantLoop<'a, C: Clock> {
    schedule: &'a Schedule,
    clock: C,
    /// The supervisor, or nobody in one process.
    control: &'a dyn RunControl,
    task: PlantTask,
    slot: CommandSlot,
    recorder: Recorder,
    /// The schedule has stimuli: each record carries `/stimulus`.
    record_stimulus: bool,
    with_controller: bool,
    ratio: u64,
    applied: Applied,
    last_sent: Option<u64>,
    figures: Figures,
    events: Vec<(u64, f64, SlotEvent)>,
    sleep_on_events: bool,
    decisions: DecisionLog<PlantDecision>,
    /// The commands taken up, for an ECU on the bus that replay cannot run.
    taken_log: DecisionLog<TakenCommand>,
    /// The command latched since the last choice: its tag and the frame it answers.
    taken: Option<(u64, u64)>,
    bad_decided: u64,
    /// When each cycle's parts happened (`plant.timing`), and this cycle's.
    timing_log: DecisionLog<PlantTiming>,
    timing: PlantTiming,
    /// The last look at the link for a command (ns).
    last_look_ns: u64,
    /// Regressions planted for the tests of the realtime verdicts.
    pub(crate) planted: crate::planted::Planted,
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

impl<'a, C: Clock> PlantLoop<'a, C> {
    /// The loop of `schedule`'s plant under controller `kind`, on `clock`,
    /// answering to `control`, recording to `recorder` and `decisions`.
    pub(crate) fn new(
        schedule: &'a Schedule,
        clock: C,
        control: &'a dyn RunControl,
        kind: ControllerKind,
        keep: Keep,
        recorder: Recorder,
        decisions: DecisionLog<PlantDecision>,
    ) -> Result<Self> {
        let rt = &schedule.realtime;
        let task = PlantTask::new(schedule, kind, keep)?;
        let slot = CommandSlot::new(
            rt.ratio(),
            rt.command_timeout_cycles as u64,
            schedule.controller_params.failsafe.recover_cycles as u64,
            task.passive_current_a(),
        );
        Ok(PlantLoop {
            schedule,
            clock,
            control,
            applied: slot.passive(),
            task,
            slot,
            recorder,
            record_stimulus: !schedule.stimuli.is_empty(),
            with_controller: kind != ControllerKind::Passive,
            ratio: rt.ratio(),
            last_sent: None,
            figures: Figures::default(),
            events: Vec::with_capacity(MAX_EVENTS),
            sleep_on_events: super::sleeps_on_events(schedule),
            decisions,
            taken_log: DecisionLog::none(std::path::Path::new("")),
            taken: None,
            bad_decided: 0,
            timing_log: DecisionLog::none(std::path::Path::new("")),
            timing: PlantTiming::default(),
            last_look_ns: 0,
            planted: crate::planted::Planted::default(),
        })
    }

    /// Keeps every command taken up in `log` (an ECU on the bus).
    pub(crate) fn keep_taken(&mut self, log: DecisionLog<TakenCommand>) {
        self.taken_log = log;
    }

    /// Keeps each cycle's timing in `log` (`plant.timing`).
    pub(crate) fn keep_timing(&mut self, log: DecisionLog<PlantTiming>) {
        self.timing_log = log;
    }

    /// The loop: cycles until `cycles`, a stop, or the overrun policy ends it.
    pub(crate) fn run_loop<P: PlantPacing, L: PlantLink>(
        &mut self,
        pacing: &mut P,
        link: &mut L,
        cycles: u64,
    ) -> LoopEnd {
        self.begin();
        let mut k = 0;
        let mut stopped = None;
        while k < cycles {
            let c = self.cycle(k, pacing, link);
            k += c.ran as u64;
            if c.stop.is_some() {
                stopped = c.stop;
                break;
            }
        }
        self.end_loop(k, stopped, pacing)
    }

    /// Before the first cycle: allocations watched, run control's silence counted from now.
    pub(crate) fn begin(&mut self) {
        alloc_count::watch();
        self.control.reset();
    }

    /// After the last cycle, `k` of them run: the loop's end.
    pub(crate) fn end_loop<P: PlantPacing>(
        &mut self,
        k: u64,
        stopped: Option<StopReason>,
        pacing: &P,
    ) -> LoopEnd {
        if k > 0 {
            self.timing_log.push(&self.timing);
        }
        LoopEnd {
            cycles: k,
            stopped,
            overruns: pacing.overruns(),
        }
    }

    /// Cycle `k` of the loop, whether it ran and why the loop must stop after
    /// it, if it must. [`Self::run_loop`] is these in a row; a session
    /// (`super::stepper`) calls them one at a time, so both take one path.
    #[inline]
    pub(crate) fn cycle<P: PlantPacing, L: PlantLink>(
        &mut self,
        k: u64,
        pacing: &mut P,
        link: &mut L,
    ) -> CycleEnd {
        let ran = |stop| CycleEnd {
            ran: true,
            stop: Some(stop),
        };
        if rt::stop_requested() {
            return CycleEnd {
                ran: false,
                stop: Some(if rt::parent_gone() {
                    StopReason::SupervisorDied
                } else {
                    StopReason::Signal
                }),
            };
        }
        if self.recorder.failed() {
            return CycleEnd {
                ran: false,
                stop: Some(StopReason::Recorder),
            };
        }
        let (woke, wake_ns) = pacing.start();
        if k > 0 {
            self.timing_log.push(&self.timing);
        }
        self.timing = PlantTiming {
            planned_ns: (woke as i64 - wake_ns) as u64,
            ..PlantTiming::default()
        };
        self.timing.woke = self.timing.offset(woke);
        let mut rec = CycleRecord::at(k, woke, wake_ns);
        let mut decision = PlantDecision::empty();
        if self.with_controller {
            // A command that came in after the last watch ended is taken up now.
            if let Some(c) = link.poll_command() {
                self.take_up(c, woke, &mut rec);
            }
            self.last_look_ns = woke;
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
            return ran(StopReason::ModelFailed(k));
        }
        if !self.task.is_finite() {
            // Nothing after a NaN means anything: stop at once, the bad cycle recorded.
            let mut rec = rec;
            self.fill_record(&mut rec, &frame, 0);
            pacing.record(&self.recorder, rec);
            decision.flags |= PlantDecision::NON_FINITE;
            self.decisions.push(&decision);
            return ran(StopReason::NonFinite(k));
        }
        let exec_ns = self.publish(k, &frame, pacing, link, woke);
        rec.residual_seq = link.residual_seq();
        self.figures.wake.record_ns(wake_ns);
        self.decisions.push(&decision);
        if link.peer_failed() {
            // In one process the controller's law failed on this frame: nothing answers it.
            self.fill_record(&mut rec, &frame, exec_ns);
            pacing.record(&self.recorder, rec);
            return ran(StopReason::ControllerFailed(k));
        }
        if self.with_controller && k % self.ratio == 0 {
            if let Some(why) = self.watch(k, pacing, link, &mut rec) {
                self.fill_record(&mut rec, &frame, exec_ns);
                pacing.record(&self.recorder, rec);
                return ran(why);
            }
        }
        self.fill_record(&mut rec, &frame, exec_ns);
        pacing.record(&self.recorder, rec);
        if k % HEARTBEAT_EVERY == 0 {
            self.heartbeat(HeartbeatMsg::RUNNING, k);
            if let Some(why) = self.control.check() {
                return ran(why);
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
        CycleEnd {
            ran: true,
            stop: why,
        }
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
        d.flags |= if a.deadline_miss {
            PlantDecision::DEADLINE_MISS
        } else {
            0
        } | if a.plant_failsafe {
            PlantDecision::PLANT_FAILSAFE
        } else {
            0
        };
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
    fn publish<P: PlantPacing, L: PlantLink>(
        &mut self,
        k: u64,
        frame: &SensorFrame,
        pacing: &P,
        link: &mut L,
        woke: u64,
    ) -> u64 {
        let extra = Delay::at(&self.schedule.realtime.plant_delays, k);
        if extra > 0 && pacing.injects_delays() {
            self.clock.spin_until(self.clock.now_ns() + extra);
        }
        if link.wants_truth() {
            link.take_truth(self.task.ideal_estimate());
        }
        if link.wants_signals() {
            link.take_signals(&self.task.signals());
        }
        let ready = self.clock.now_ns();
        if self.planted.late_publish && pacing.injects_delays() {
            // A planted regression: time no measured figure covers.
            self.clock
                .spin_until(ready + crate::planted::LATE_PUBLISH_NS);
        }
        let mut msg = SensorMsg::of(k, frame);
        msg.published_ns = self.clock.now_ns();
        link.send_sensor(k, &msg);
        if self.sleep_on_events {
            link.notify_frame();
        }
        self.last_sent = Some(k);
        let t = &mut self.timing;
        (t.ready, t.published) = (t.offset(ready), t.offset(msg.published_ns));
        self.figures
            .frame_latency
            .record_ns(msg.published_ns as i64 - t.planned_ns as i64);
        let exec_ns = ready - woke;
        self.figures.exec.record_ns(exec_ns as i64);
        exec_ns
    }

    /// Watches for the answer to frame k until the pacing's deadline: in real
    /// time until just before the next step, in lockstep until every message
    /// the link expects for it is in (however long that takes, looking at run
    /// control and saying it is alive meanwhile). A reason when the run must stop.
    #[inline]
    fn watch<P: PlantPacing, L: PlantLink>(
        &mut self,
        k: u64,
        pacing: &mut P,
        link: &mut L,
        rec: &mut CycleRecord,
    ) -> Option<StopReason> {
        let all = pacing.waits_for_all();
        let started = self.clock.now_ns();
        let deadline = pacing.watch_deadline(started);
        let mut next_look = started + LONG_WAIT_LOOK_NS;
        loop {
            let look = self.clock.now_ns();
            if let Some(c) = link.poll_command() {
                self.take_up(c, self.clock.now_ns(), rec);
            }
            self.last_look_ns = look;
            let answered = self.slot.latched().is_some_and(|l| l.cycle >= k);
            let done = if all {
                link.lockstep_done(answered)
            } else {
                answered
            };
            if done {
                return None;
            }
            let now = self.clock.now_ns();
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
                if let Some(why) = self.control.check() {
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
        if self.planted.drop_command && c.cycle % 20 == 19 {
            // A planted regression: a slot that loses a good command.
            return;
        }
        match self.slot.take_up(c, self.last_sent) {
            TakeUpOutcome::Repeated => return,
            TakeUpOutcome::Unmatched => {
                self.figures.unmatched += 1;
                return;
            }
            TakeUpOutcome::Taken => {
                self.taken = Some((command_tag(&c), c.cycle));
                if self.taken_log.keeps() {
                    self.taken_log.push(&TakenCommand {
                        tag: command_tag(&c),
                        answers: c.cycle,
                        current_a: c.current_cmd_a,
                        failsafe: c.failsafe,
                    });
                }
            }
        }
        self.timing
            .take_up(c.cycle, t_ns, self.last_look_ns, c.sent_ns);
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
        (p.heave_m, p.heave_rate_mps, p.pitch_rad, p.pitch_rate_radps) =
            (s.heave_m, s.heave_rate_mps, s.pitch_rad, s.pitch_rate_radps);
        (p.roll_rad, p.roll_rate_radps, p.yaw_rate_radps) =
            (s.roll_rad, s.roll_rate_radps, s.yaw_rate_radps);
        (
            p.heave_accel_mps2,
            p.pitch_accel_radps2,
            p.roll_accel_radps2,
            p.lateral_accel_mps2,
        ) = (
            o.heave_accel_mps2,
            o.pitch_accel_radps2,
            o.roll_accel_radps2,
            o.lateral_accel_mps2,
        );
        p.wheel_m = s.wheel_m;
        p.deflection_m = o.deflection_m;
        p.damper_force_n = o.damper_force_n;
        p.tyre_force_n = o.tyre_force_n;
        p.current_eff_a = o.current_eff_a;
        r.sensors = SensorFrameMsg::of(r.state.cycle, s.time_s, &frame.values, frame.valid);
        r.command.current_cmd_a = self.applied.current_a;
        r.command.plant_failsafe = self.applied.plant_failsafe;
        r.timing.exec_us = us(exec_ns as i64);
        if self.record_stimulus {
            let cycle = r.stimulus.cycle;
            r.stimulus = StimulusMsg {
                cycle,
                ..self.task.stimulus()
            };
        }
        r.set_time(s.time_s);
    }

    #[inline]
    fn note(&mut self, cycle: u64, h: SlotEvent) {
        if self.events.len() < MAX_EVENTS {
            self.events.push((cycle, self.task.state().time_s, h));
        }
    }

    /// Says the loop's state to its run control.
    #[inline]
    pub(crate) fn heartbeat(&self, state: u32, cycle: u64) {
        self.control.heartbeat(
            state,
            cycle,
            self.figures.wake.p99_us(),
            self.figures.misses,
        );
    }

    /// Ends the loop: the recording closed, the figures and events as its result.
    pub(crate) fn finish(self, end: LoopEnd, facts: LoopFacts) -> Ended {
        let LoopEnd {
            cycles,
            stopped,
            overruns,
        } = end;
        let LoopFacts {
            sched_policy,
            mut notes,
            allocations,
            loop_started_ns,
            loop_ended_ns,
            cpu_s,
            can,
            can_messages,
            can_frames_dropped,
            residual_changes,
        } = facts;
        let (stats, record_error, xcp) = self.recorder.finish_all();
        let decisions = crate::decisions::DecisionCount {
            written: self.decisions.count(),
            overflow: self.decisions.overflow(),
        };
        if self.taken_log.overflow() > 0 {
            notes.push(format!(
                "decisions: {} commands taken up did not fit the taken-command file; this run cannot be replayed",
                self.taken_log.overflow()
            ));
        }
        if let Err(e) = self.taken_log.finish() {
            notes.push(format!("decisions: {e}"));
        }
        if let Err(e) = self.decisions.finish() {
            notes.push(format!("decisions: {e}"));
        }
        if let Err(e) = self.timing_log.finish() {
            notes.push(format!("timing: {e}"));
        }
        if let Some(e) = &record_error {
            notes.push(format!("recording failed: {e}"));
        }
        let passive_a = self.task.passive_current_a();
        let mut events: Vec<Event> = self
            .events
            .iter()
            .map(|&(cycle, time_s, h)| Event {
                cycle,
                time_s,
                what: describe_slot_event(h, passive_a),
            })
            .collect();
        let last_time_s = self.task.state().time_s;
        if let Some(why) = stopped {
            events.push(Event {
                cycle: cycles,
                time_s: last_time_s,
                what: why.describe(),
            });
        }
        let non_finite_at = match stopped {
            Some(StopReason::NonFinite(k)) => {
                self.task.non_finite_field().map(|(field, v)| (k, field, v))
            }
            _ => None,
        };
        let non_finite = non_finite_at.map(|(k, field, v)| format!("cycle {k}: {field} = {v}"));
        let model_error = match stopped {
            Some(StopReason::ModelFailed(k)) => {
                self.task.fault().map(|e| format!("cycle {k}: {e}"))
            }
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
            frame_latency_us: f.frame_latency.stats_us(),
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
            can_messages,
            residual_changes,
            can_frames_recorded: stats.can_frames,
            can_frames_dropped,
            lockstep_abort: match stopped {
                Some(why @ StopReason::ControllerSilent(_)) => Some(why.describe()),
                _ => None,
            },
            decisions,
            xcp: xcp.as_ref().map(crate::calibrate::XcpSummary::of),
        };
        Ended {
            result,
            record_error,
            trace: outcome.trace,
            non_finite: non_finite_at,
        }
    }
}

/// A slot event as the run's events say it (worded after the loop, which only notes it).
fn describe_slot_event(e: SlotEvent, passive_a: f64) -> String {
    match e {
        SlotEvent::Silent(n) => {
            format!("no command for {n} cycles: controller silent, passive current {passive_a} A")
        }
        SlotEvent::Resumed => "commands again: control resumed".to_string(),
        SlotEvent::LinkFault => {
            format!("a command frame failed its E2E check: passive current {passive_a} A")
        }
        SlotEvent::LinkClean => "command frames clean again".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::clock::ManualClock;
    use crate::closed_loop::control::Unsupervised;
    use crate::closed_loop::link::{Answerer, InProcess};
    use crate::closed_loop::pacing::Periodic;
    use crate::closed_loop::ControllerTask;
    use skyloop_schedule::limits::PLANT_PERIOD_NS;
    use skyloop_schedule::Overrun;

    fn schedule(delays: &[Delay]) -> Schedule {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../schedules/ride_grade_b_80kmh.toml");
        let mut s = Schedule::resolve(&path, &["duration_s=0.5".parse().unwrap()], None)
            .unwrap()
            .schedule;
        s.realtime.plant_delays = delays.to_vec();
        s.realtime.overrun = Overrun::Skip;
        s
    }

    /// The realtime loop, wall clock and processes left out: periodic wake-ups
    /// on a hand-moved clock, the controller answering on the same thread.
    fn run_on(clock: &ManualClock, s: &Schedule) -> PlantResult {
        let task = ControllerTask::new(s, ControllerKind::NnPid)
            .unwrap()
            .unwrap();
        let mut link = InProcess::new(Answerer::Task(task), s);
        let mut plant = PlantLoop::new(
            s,
            clock,
            &Unsupervised,
            ControllerKind::NnPid,
            Keep::Figures,
            Recorder::off(),
            DecisionLog::none(std::path::Path::new("")),
        )
        .unwrap();
        let start_ns = clock.now_ns();
        let end = plant.run_loop(
            &mut Periodic::new(clock, start_ns, PLANT_PERIOD_NS, s.realtime.overrun),
            &mut link,
            s.cycles(),
        );
        alloc_count::unwatch();
        let facts = LoopFacts {
            sched_policy: rt::SchedPolicy::default(),
            notes: Vec::new(),
            allocations: (0, 0),
            loop_started_ns: start_ns,
            loop_ended_ns: clock.now_ns(),
            cpu_s: 0.0,
            can: None,
            can_messages: None,
            can_frames_dropped: 0,
            residual_changes: None,
        };
        plant.finish(end, facts).result
    }

    #[test]
    fn on_a_clock_that_only_moves_when_waited_on_the_loop_sees_exactly_the_injected_delay() {
        let clock = ManualClock::new(1_000_000_000);
        let delay = Delay {
            extra_ns: 500_000,
            from_cycle: 100,
            to_cycle: 199,
        };
        let r = run_on(&clock, &schedule(&[delay]));
        assert_eq!(r.cycles, 500);
        // Every wake-up on time, every answer in the same period: no miss, no overrun.
        assert_eq!(
            (r.wake_latency_us.max, r.overruns, r.deadline_misses),
            (0.0, 0, 0)
        );
        // A hundred cycles of 500 us of work, the other four hundred none (to
        // the histogram's three significant digits).
        assert!(
            (r.exec_plant_us.max - 500.0).abs() <= 0.5,
            "{:?}",
            r.exec_plant_us
        );
        assert_eq!(r.exec_plant_us.p50, 0.0);
        assert!(
            (r.exec_plant_us.mean - 100.0).abs() <= 0.1,
            "{:?}",
            r.exec_plant_us
        );
        // The loop ended on the clock's last planned wake-up.
        assert_eq!(clock.now_ns(), 1_000_000_000 + 499 * PLANT_PERIOD_NS);
    }

    #[test]
    fn work_past_the_next_wake_up_is_an_overrun_that_skips_the_periods_it_ran_into() {
        let clock = ManualClock::new(0);
        // 2.5 ms of work in cycle 200: it ends 1.5 ms past wake-up 201, so
        // wake-ups 201 and 202 are skipped and cycle 201 runs at 203 ms.
        let delay = Delay {
            extra_ns: 2_500_000,
            from_cycle: 200,
            to_cycle: 200,
        };
        let r = run_on(&clock, &schedule(&[delay]));
        assert_eq!((r.cycles, r.overruns), (500, 1));
        assert_eq!(clock.now_ns(), 501 * PLANT_PERIOD_NS);
        // The answer to frame 200 came within its period (the controller answers at once).
        assert_eq!(r.deadline_misses, 0);
    }
}

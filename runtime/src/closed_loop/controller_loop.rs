//! The controller's loop: runs the controller task on the frames the plant
//! sends, in the controller node.
//!
//! In realtime it wakes on its own period and phase, takes the newest frame
//! (waiting for it, when the plant woke late, until 150 us before the plant's
//! next step), processes it and publishes the damper command with its timing. A
//! controller N times slower answers every N-th frame, the ones the plant counts
//! as due. In lockstep it answers every frame as soon as it arrives.

use serde::{Deserialize, Serialize};
use skyloop_io::can::e2e::LinkCounters;
use skyloop_io::messages::{CommandMsg, HeartbeatMsg, SensorMsg};

use super::clock::Clock;
use super::control::{RunControl, HEARTBEAT_EVERY};
use super::controller_task::{command_msg, controller_input, input_hash, ControllerTask};
use super::link::ControllerLink;
use super::pacing::{lockstep_pause, periods_behind};
use crate::alloc_count;
use crate::calibrate::stimulus::{Outside, TunableStimuli};
use crate::decisions::{hash_f64, ControllerDecision, DecisionLog, InputRecord, NONE};
use crate::rt;
use crate::timing::{Hist, Stats};
use skyloop_schedule::{Delay, Schedule, Task};

/// How long before the plant's next step the controller gives up waiting for a late frame (ns).
pub(crate) const FRAME_WAIT_MARGIN_NS: u64 = 150_000;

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
    pub decisions: crate::decisions::DecisionCount,
    /// The error the law's FMU returned, with the frame's cycle: the node stopped there.
    #[serde(default)]
    pub model_error: Option<String>,
    /// Every calibration it applied through XCP, at its activation: what replay applies again.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub calibrations: Vec<crate::calibrate::ControllerChange>,
    /// Calibrations applied beyond those kept.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub calibrations_unkept: u64,
    /// Changes the schedule's `tunable.*` stimuli made (each value a window
    /// set, each return at a window's end): not calibrations, since a
    /// replay computes them again from the schedule; `/stimulus` has their values.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub tunable_stimulus_changes: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// One activation: when it woke and how late (ns).
pub(crate) struct Wake {
    woke_ns: u64,
    latency_ns: i64,
    /// When it had its frame, or gave up waiting for it.
    frame_ns: u64,
    /// The due frame had not come by the period's margin: it made do with what it had.
    made_do: bool,
}

/// The pacing of the controller's loop.
pub(crate) trait ControllerPacing {
    /// Waits for the next activation and its frame (into `newest`); `None` ends the loop.
    fn next<C: Clock, L: ControllerLink>(
        &mut self,
        node: &ControllerLoop<'_, C>,
        link: &mut L,
        newest: &mut Option<(SensorMsg, bool)>,
    ) -> Option<Wake>;
    /// After the activation: periods skipped because it ran past them.
    fn finish<C: Clock>(&mut self, clock: &C) -> u64;
}

/// Own period and phase on the loop's clock (the plant's pacing is
/// `pacing::Periodic`; the controller's waits for its frame as well).
pub(crate) struct ControllerPeriodic {
    planned_ns: u64,
    task: Task,
    ratio: u64,
}

impl ControllerPeriodic {
    /// Activation 0 at `start_ns` plus the task's phase, then every period;
    /// frames due every `ratio`-th cycle.
    pub(crate) fn new(start_ns: u64, task: Task, ratio: u64) -> Self {
        ControllerPeriodic {
            planned_ns: start_ns + task.phase_ns,
            task,
            ratio,
        }
    }
}

impl ControllerPacing for ControllerPeriodic {
    #[inline]
    fn next<C: Clock, L: ControllerLink>(
        &mut self,
        node: &ControllerLoop<'_, C>,
        link: &mut L,
        newest: &mut Option<(SensorMsg, bool)>,
    ) -> Option<Wake> {
        node.clock.sleep_until(self.planned_ns);
        let woke_ns = node.clock.now_ns();
        // Take the newest frame; if this period's has not come yet (the plant woke
        // late, or skipped a period and runs a frame behind), wait for it until the
        // period's deadline margin, then make do.
        let until = woke_ns
            + self
                .task
                .period_ns
                .saturating_sub(self.task.phase_ns)
                .saturating_sub(FRAME_WAIT_MARGIN_NS);
        loop {
            if let Some(m) = link.poll_sensor() {
                *newest = Some(m);
            }
            let fresh = newest
                .is_some_and(|m| Some(m.0.cycle) != node.last_cycle && m.0.cycle % self.ratio == 0);
            if fresh {
                return Some(Wake {
                    woke_ns,
                    latency_ns: woke_ns as i64 - self.planned_ns as i64,
                    frame_ns: node.clock.now_ns(),
                    made_do: false,
                });
            }
            if node.clock.now_ns() >= until || rt::stop_requested() {
                break;
            }
            std::hint::spin_loop();
        }
        Some(Wake {
            woke_ns,
            latency_ns: woke_ns as i64 - self.planned_ns as i64,
            frame_ns: node.clock.now_ns(),
            made_do: true,
        })
    }

    #[inline]
    fn finish<C: Clock>(&mut self, clock: &C) -> u64 {
        self.planned_ns += self.task.period_ns;
        let now = clock.now_ns();
        if now <= self.planned_ns {
            return 0;
        }
        let skipped = periods_behind(self.planned_ns, self.task.period_ns, now);
        self.planned_ns += skipped * self.task.period_ns;
        skipped
    }
}

/// Woken by each frame's event, in real time (`trigger = "frame"`): the
/// activation's latency is from the frame's publication to the wake-up.
pub(crate) struct FrameTrigger {
    /// Frames due every `ratio`-th cycle.
    pub ratio: u64,
}

/// How long a frame-triggered wait sleeps before it looks at run control again.
const FRAME_WAIT_SLICE_NS: u64 = 20_000_000;

/// A spinning controller looks at run control every this many polls: often
/// enough to stop within microseconds, rarely enough to cost nothing.
const STOP_LOOK_SPINS: u32 = 4096;

impl ControllerPacing for FrameTrigger {
    #[inline]
    fn next<C: Clock, L: ControllerLink>(
        &mut self,
        node: &ControllerLoop<'_, C>,
        link: &mut L,
        newest: &mut Option<(SensorMsg, bool)>,
    ) -> Option<Wake> {
        loop {
            if let Some(m) = link.poll_sensor() {
                *newest = Some(m);
                if Some(m.0.cycle) != node.last_cycle && m.0.cycle % self.ratio == 0 {
                    let woke_ns = node.clock.now_ns();
                    return Some(Wake {
                        woke_ns,
                        latency_ns: woke_ns as i64 - m.0.published_ns as i64,
                        frame_ns: woke_ns,
                        made_do: false,
                    });
                }
            }
            if rt::stop_requested() || node.supervisor_stopped() {
                return None;
            }
            link.wait_sensor(FRAME_WAIT_SLICE_NS);
        }
    }

    #[inline]
    fn finish<C: Clock>(&mut self, _clock: &C) -> u64 {
        0
    }
}

/// Every frame as soon as it arrives, a garbled one too: the plant waits for
/// the answer to each.
pub(crate) struct ControllerLockstep {
    /// Polls to spin before yielding (`pacing::spin_polls`).
    pub spin_polls: u32,
}

impl ControllerPacing for ControllerLockstep {
    #[inline]
    fn next<C: Clock, L: ControllerLink>(
        &mut self,
        node: &ControllerLoop<'_, C>,
        link: &mut L,
        newest: &mut Option<(SensorMsg, bool)>,
    ) -> Option<Wake> {
        let mut spins = 0u32;
        let polls = std::cell::Cell::new(0);
        loop {
            if let Some(m) = link.poll_sensor() {
                *newest = Some(m);
                let woke_ns = node.clock.now_ns();
                return Some(Wake {
                    woke_ns,
                    latency_ns: 0,
                    frame_ns: woke_ns,
                    made_do: false,
                });
            }
            spins = spins.wrapping_add(1);
            if spins % STOP_LOOK_SPINS == 0 && (rt::stop_requested() || node.supervisor_stopped()) {
                return None;
            }
            // Lockstep is not real time: after a short spin, leave the cores to whoever has work.
            lockstep_pause(&polls, self.spin_polls);
        }
    }

    fn finish<C: Clock>(&mut self, _clock: &C) -> u64 {
        0
    }
}

/// The controller's loop while it runs.
pub(crate) struct ControllerLoop<'a, C: Clock> {
    schedule: &'a Schedule,
    clock: C,
    control: &'a dyn RunControl,
    task: ControllerTask,
    last_cycle: Option<u64>,
    wake: Hist,
    exec: Hist,
    activations: u64,
    commands: u64,
    send_failures: u64,
    /// The period index since the start, skipped wake-ups counted: what
    /// `[[inject]]` cycles and a command's `task_cycle` mean.
    task_cycle: u64,
    skipped_periods: u64,
    /// Frame-triggered over shared memory: wake the plant after each command.
    sleep_on_events: bool,
    decisions: DecisionLog<ControllerDecision>,
    /// Each activation's input as taken (CAN; none kept elsewhere).
    inputs: DecisionLog<InputRecord>,
    /// The law's FMU failed answering this frame's cycle: the loop ends.
    model_error: Option<String>,
    /// New calibrations from the XCP slave, applied before a frame is processed.
    tuner: crate::calibrate::Tuner<'a>,
    /// The schedule's `tunable.*` stimuli, applied after the calibrations, before a frame.
    stimuli: TunableStimuli,
    /// Regressions planted for the tests of the realtime verdicts.
    pub(crate) planted: crate::planted::Planted,
}

impl<'a, C: Clock> ControllerLoop<'a, C> {
    /// The loop of `task` under `schedule`, on `clock`, answering to
    /// `control`, its decisions to `decisions`, its calibrations from `tuner`.
    pub(crate) fn new(
        schedule: &'a Schedule,
        clock: C,
        control: &'a dyn RunControl,
        task: ControllerTask,
        decisions: DecisionLog<ControllerDecision>,
        tuner: crate::calibrate::Tuner<'a>,
    ) -> Self {
        ControllerLoop {
            schedule,
            clock,
            control,
            task,
            last_cycle: None,
            wake: Hist::new(),
            exec: Hist::new(),
            activations: 0,
            commands: 0,
            send_failures: 0,
            task_cycle: 0,
            skipped_periods: 0,
            sleep_on_events: super::sleeps_on_events(schedule),
            decisions,
            inputs: DecisionLog::none(std::path::Path::new("")),
            model_error: None,
            tuner,
            stimuli: TunableStimuli::new(schedule),
            planted: crate::planted::Planted::default(),
        }
    }

    /// Keeps each activation's input in `log` (`controller.inputs`, on CAN).
    pub(crate) fn keep_inputs(&mut self, log: DecisionLog<InputRecord>) {
        self.inputs = log;
    }

    /// Whether commands wake the plant (frame-triggered over shared memory).
    pub(crate) fn sleeps_on_events(&self) -> bool {
        self.sleep_on_events
    }

    /// The loop: until the supervisor or a signal stops it.
    pub(crate) fn run_loop<P: ControllerPacing, L: ControllerLink>(
        &mut self,
        pacing: &mut P,
        link: &mut L,
    ) {
        alloc_count::watch();
        self.control.reset();
        let mut newest: Option<(SensorMsg, bool)> = None;
        while !rt::stop_requested() && !self.supervisor_stopped() && self.model_error.is_none() {
            let Some(wake) = pacing.next(self, link, &mut newest) else {
                break;
            };
            if self
                .schedule
                .realtime
                .controller_kill_at
                .is_some_and(|k| self.task_cycle >= k)
            {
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
            if self.activations % HEARTBEAT_EVERY == 0 {
                self.heartbeat(HeartbeatMsg::RUNNING);
            }
            self.activations += 1;
            self.task_cycle += 1;
            let skipped = pacing.finish(&self.clock);
            self.task_cycle += skipped;
            self.skipped_periods += skipped;
        }
    }

    /// Ends the loop: its figures as the node's result, with what the node
    /// knows besides (policy, notes, allocations, the CAN counters); and the
    /// law's error, if it failed.
    pub(crate) fn finish(
        self,
        sched_policy: rt::SchedPolicy,
        notes: Vec<String>,
        allocations: (u64, u64),
        can: Option<LinkCounters>,
    ) -> (ControllerResult, crate::error::Result<()>, Option<String>) {
        self.heartbeat(HeartbeatMsg::DONE);
        let result = ControllerResult {
            cycles: self.activations,
            cpu_s: rt::cpu_time_s(),
            commands: self.commands,
            skipped_periods: self.skipped_periods,
            wake_latency_us: self.wake.stats_us(),
            exec_us: self.exec.stats_us(),
            sched_policy,
            rt_allocations: allocations.0,
            transport_allocations: allocations.1,
            send_failures: self.send_failures,
            notes,
            can,
            decisions: crate::decisions::DecisionCount {
                written: self.decisions.count(),
                overflow: self.decisions.overflow(),
            },
            model_error: self.model_error.clone(),
            calibrations: self.tuner.applied(),
            calibrations_unkept: self.tuner.overflow,
            tunable_stimulus_changes: self.stimuli.changes(),
        };
        let flushed = self
            .decisions
            .finish()
            .and(self.inputs.finish())
            .map(|_| ());
        (result, flushed, self.model_error)
    }

    /// Processes frame `m` and sends the command that answers it.
    #[inline]
    fn answer<L: ControllerLink>(
        &mut self,
        m: &SensorMsg,
        link_ok: bool,
        fresh: bool,
        wake: &Wake,
        link: &mut L,
    ) {
        let input = controller_input(m.frame(), m.alive_counter, fresh, link_ok);
        // A calibration takes effect here, at the period's boundary, before
        // the frame; a tunable stimulus after it, winning inside its window.
        let mut outside = Outside {
            task: &mut self.task,
            stimuli: &mut self.stimuli,
        };
        self.tuner.poll(&mut outside, self.task_cycle, m.cycle);
        self.stimuli.apply(&mut self.task, m.cycle);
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
            planned_ns: (wake.woke_ns as i64 - wake.latency_ns) as u64,
            woke_ns: wake.woke_ns,
            frame_ns: wake.frame_ns,
            sent_ns: NONE,
        });
        if self.inputs.keeps() {
            self.inputs.push(&InputRecord {
                task_cycle: self.task_cycle,
                input,
                dropped: link.dropped(),
            });
        }
        let extra = Delay::at(&self.schedule.realtime.controller_delays, self.task_cycle);
        if extra > 0 {
            self.clock.spin_until(self.clock.now_ns() + extra);
        }
        let sent_ns = self.clock.now_ns();
        self.decisions.amend_last(|d| d.sent_ns = sent_ns);
        if self.planted.controller_sleep && self.task_cycle % 10 == 0 {
            // A planted regression: time no measured figure covers.
            self.clock
                .spin_until(sent_ns + crate::planted::CONTROLLER_SLEEP_NS);
        }
        let exec_ns = sent_ns - wake.woke_ns;
        let msg = CommandMsg {
            sent_ns,
            wake_latency_ns: wake.latency_ns,
            exec_ns,
            calibration: self.tuner.seq(),
            ..command_msg(&cmd, m, self.task_cycle)
        };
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
        self.control
            .heartbeat(state, self.activations, self.wake.p99_us(), 0);
    }

    #[inline]
    fn supervisor_stopped(&self) -> bool {
        self.control.check().is_some()
    }
}

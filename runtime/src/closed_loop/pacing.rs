//! How the plant's loop is paced, as a type the loop is built from: periodic
//! wake-ups on a clock ([`Periodic`]) or in lockstep with the controller
//! ([`Lockstep`]). Each reads time through the [`Clock`] it is given.

use skyloop_io::record::{CycleRecord, Recorder};

use super::clock::Clock;
use skyloop_schedule::Overrun;

/// Margin before the next wake-up at which the plant stops watching for a command (ns).
const WATCH_GUARD_NS: u64 = 30_000;
/// How often a long wait looks at run control and says it is alive (ns).
pub const LONG_WAIT_LOOK_NS: u64 = 100_000_000;

/// Why a loop stopped before its last cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT or SIGTERM.
    Signal,
    /// The supervisor sent STOP.
    Supervisor,
    /// `overrun = "stop"` after this many overruns in a row.
    Overruns(u32),
    /// The recorder failed: the run stops rather than lose what it would record.
    Recorder,
    /// The supervisor died (its parent-death signal, or no sign of life for
    /// a while: see the node's watch).
    SupervisorDied,
    /// The plant's state went non-finite at this cycle.
    NonFinite(u64),
    /// The plant FMU returned an error at this cycle.
    ModelFailed(u64),
    /// The controller's law (an FMU) failed answering this cycle's frame, in one process.
    ControllerFailed(u64),
    /// In lockstep, the controller gave no answer for this long (ms): the
    /// run stops with an error rather than go on without it.
    ControllerSilent(u64),
}

impl StopReason {
    /// Said in events and summaries.
    pub fn describe(self) -> String {
        match self {
            StopReason::Signal => "stopped by a signal".into(),
            StopReason::Supervisor => "stopped by the supervisor".into(),
            StopReason::Overruns(n) => format!("{n} consecutive overruns (overrun = \"stop\")"),
            StopReason::Recorder => "the recording failed".into(),
            StopReason::SupervisorDied => "the supervisor died: the node stopped on its own".into(),
            StopReason::NonFinite(k) => format!("the plant's state went non-finite at cycle {k}"),
            StopReason::ModelFailed(k) => format!("the plant's FMU failed at cycle {k}"),
            StopReason::ControllerFailed(k) => format!("the controller's FMU failed at cycle {k}"),
            StopReason::ControllerSilent(ms) => format!(
                "the controller gave no answer for {:.1} s in lockstep (run.lockstep_silence_s)",
                ms as f64 / 1e3
            ),
        }
    }
}

/// The pacing of the plant's loop. No method has a default: a pacing that
/// wraps another (one process's `Keeping`, a held session's `Held`) must say
/// what it does with each, so a method added here cannot pass one by.
pub trait PlantPacing {
    /// Waits for the cycle's start; returns the wake-up time and its latency (ns).
    fn start(&mut self) -> (u64, i64);
    /// Until when to watch for the answer to this cycle's frame.
    fn watch_deadline(&self, now_ns: u64) -> u64;
    /// Between two looks at the link while watching.
    fn pause(&self);
    /// Whether the watch waits for every message the link expects for the
    /// frame, a refused one ending it as an answer does (lockstep), or only
    /// for a good answer until its deadline (a clock).
    fn waits_for_all(&self) -> bool;
    /// What a watch that reached its deadline unanswered means: nothing for a
    /// clock (a deadline miss, judged at the next choice), a silent controller
    /// that stops the run in lockstep.
    fn deadline_passed(&self, waited_ns: u64) -> Option<StopReason>;
    /// Hands a record to the recorder.
    fn record(&self, recorder: &Recorder, r: CycleRecord);
    /// After the cycle's work: the next period; a reason when the loop must stop.
    fn finish_cycle(&mut self) -> Option<StopReason>;
    /// Cycles whose work ran past the next wake-up.
    fn overruns(&self) -> u64;
    /// Wake-ups the last cycle's overrun skipped.
    fn skipped_last(&self) -> u32;
    /// Whether `[[inject]]` delays are spun: not in one process, where
    /// nothing waits on the wall clock.
    fn injects_delays(&self) -> bool;
}

/// The wake-ups a cycle that ended at `now_ns` ran past, the one planned at
/// `planned_ns` (before `now_ns`) included, on a period of `period_ns`: the
/// periods an overrun skips. The one reckoning of both loops.
#[inline]
pub fn periods_behind(planned_ns: u64, period_ns: u64, now_ns: u64) -> u64 {
    (now_ns - planned_ns) / period_ns + 1
}

/// Absolute-time wake-ups on a clock, with an overrun policy.
pub struct Periodic<C: Clock> {
    clock: C,
    planned_ns: u64,
    period_ns: u64,
    policy: Overrun,
    overruns: u64,
    in_a_row: u32,
    skipped_last: u32,
}

impl<C: Clock> Periodic<C> {
    /// Cycle 0 at `start_ns`, then every `period_ns`, on `clock`.
    pub fn new(clock: C, start_ns: u64, period_ns: u64, policy: Overrun) -> Self {
        Periodic {
            clock,
            planned_ns: start_ns,
            period_ns,
            policy,
            overruns: 0,
            in_a_row: 0,
            skipped_last: 0,
        }
    }
}

impl<C: Clock> PlantPacing for Periodic<C> {
    #[inline]
    fn start(&mut self) -> (u64, i64) {
        self.clock.sleep_until(self.planned_ns);
        let woke = self.clock.now_ns();
        (woke, woke as i64 - self.planned_ns as i64)
    }

    #[inline]
    fn watch_deadline(&self, _now_ns: u64) -> u64 {
        // Until just before the next step, where a missing answer is a deadline
        // miss: watching longer would delay that step.
        self.planned_ns + self.period_ns - WATCH_GUARD_NS
    }

    #[inline]
    fn pause(&self) {
        std::hint::spin_loop();
    }

    fn waits_for_all(&self) -> bool {
        false
    }

    fn deadline_passed(&self, _waited_ns: u64) -> Option<StopReason> {
        None
    }

    #[inline]
    fn record(&self, recorder: &Recorder, r: CycleRecord) {
        recorder.push(r);
    }

    #[inline]
    fn finish_cycle(&mut self) -> Option<StopReason> {
        self.planned_ns += self.period_ns;
        self.skipped_last = 0;
        let now = self.clock.now_ns();
        if now <= self.planned_ns {
            self.in_a_row = 0;
            return None;
        }
        // The cycle's work ran past the next wake-up.
        self.overruns += 1;
        self.in_a_row += 1;
        match self.policy {
            Overrun::Skip => {
                let behind = periods_behind(self.planned_ns, self.period_ns, now);
                self.planned_ns += behind * self.period_ns;
                self.skipped_last = behind.min(u32::MAX as u64) as u32;
                None
            }
            Overrun::CatchUp => None,
            Overrun::Stop(n) => (self.in_a_row >= n).then_some(StopReason::Overruns(n)),
        }
    }

    fn overruns(&self) -> u64 {
        self.overruns
    }

    fn skipped_last(&self) -> u32 {
        self.skipped_last
    }

    fn injects_delays(&self) -> bool {
        true
    }
}

/// No clock: the plant waits for each answer before its next step, as long
/// as it takes, like a debugger's breakpoint: a slow or stopped controller is
/// waited for and the result is the same. Only a controller silent for
/// `silence_ns` (`run.lockstep_silence_s`) stops the run, with an error.
pub struct Lockstep<C: Clock> {
    clock: C,
    polls: std::cell::Cell<u32>,
    spin_polls: u32,
    silence_ns: u64,
    /// In one process (`skyloop simulate`): the answer is there before the
    /// watch begins, and injected delays are not spun.
    in_process: bool,
    /// `run.lockstep_speed_max`: no faster than this many cycles a second of the
    /// wall clock (none: as fast as it goes), and the first cycle's start.
    pace: Option<(u64, Option<u64>)>,
    cycle: u64,
}

impl<C: Clock> Lockstep<C> {
    /// Pacing for a plant that shares its CPU with the controller (the nodes
    /// pin both to one in lockstep) or not; `clock` only paces and times it.
    pub fn new(clock: C, shared_cpu: bool, silence_ns: u64) -> Self {
        Lockstep {
            clock,
            polls: Default::default(),
            spin_polls: spin_polls(shared_cpu),
            silence_ns,
            in_process: false,
            pace: None,
            cycle: 0,
        }
    }

    /// The same, starting no cycle before `period_ns` of the wall clock per
    /// cycle has passed: a lockstep run a person can follow, or tune live.
    /// The clock only delays a cycle; it decides nothing of what the cycle computes.
    pub fn paced(self, period_ns: Option<u64>) -> Self {
        Lockstep {
            pace: period_ns.map(|p| (p, None)),
            ..self
        }
    }

    /// Lockstep in one process, the controller called by the link
    /// ([`super::link::InProcess`]): no wall clock decides anything.
    pub fn in_process(clock: C) -> Self {
        Lockstep {
            clock,
            polls: Default::default(),
            spin_polls: LOCKSTEP_SPIN_POLLS,
            silence_ns: u64::MAX,
            in_process: true,
            pace: None,
            cycle: 0,
        }
    }
}

/// Polls to spin before yielding: none on a CPU shared with the partner, whose
/// answer only comes once the waiter yields to it.
pub fn spin_polls(shared_cpu: bool) -> u32 {
    if shared_cpu {
        0
    } else {
        LOCKSTEP_SPIN_POLLS
    }
}

/// Polls a lockstep wait spins through before it yields the core: an answer
/// usually comes within a few microseconds, and a `sched_yield` on every poll
/// spent much of a lockstep run in system calls (see the book's performance
/// history).
pub const LOCKSTEP_SPIN_POLLS: u32 = 256;

/// One pause of a lockstep wait: a spin at first, then a yield to whoever has work
/// (two processes and the recorder share two cores).
#[inline]
pub fn lockstep_pause(polls: &std::cell::Cell<u32>, spin_polls: u32) {
    let n = polls.get();
    polls.set(n.saturating_add(1));
    if n < spin_polls {
        std::hint::spin_loop();
    } else {
        std::thread::yield_now();
    }
}

impl<C: Clock> PlantPacing for Lockstep<C> {
    #[inline]
    fn start(&mut self) -> (u64, i64) {
        if let Some((period_ns, first)) = &mut self.pace {
            let first = *first.get_or_insert_with(|| self.clock.now_ns());
            self.clock.sleep_until(first + self.cycle * *period_ns);
        }
        self.cycle += 1;
        (self.clock.now_ns(), 0)
    }

    #[inline]
    fn watch_deadline(&self, now_ns: u64) -> u64 {
        self.polls.set(0);
        now_ns.saturating_add(self.silence_ns)
    }

    #[inline]
    fn pause(&self) {
        lockstep_pause(&self.polls, self.spin_polls);
    }

    fn waits_for_all(&self) -> bool {
        true
    }

    fn deadline_passed(&self, waited_ns: u64) -> Option<StopReason> {
        Some(StopReason::ControllerSilent(waited_ns / 1_000_000))
    }

    #[inline]
    fn record(&self, recorder: &Recorder, r: CycleRecord) {
        // Lockstep runs faster than the recorder writes: wait instead of dropping.
        recorder.push_waiting(r);
    }

    fn finish_cycle(&mut self) -> Option<StopReason> {
        None
    }

    fn overruns(&self) -> u64 {
        0
    }

    /// No clock, no overrun.
    fn skipped_last(&self) -> u32 {
        0
    }

    fn injects_delays(&self) -> bool {
        !self.in_process
    }
}

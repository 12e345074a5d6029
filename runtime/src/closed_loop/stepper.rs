//! The one-process closed loop stepped from outside, a cycle at a time: the
//! loop of `skyloop simulate` ([`super::simulate`] is a [`Stepper`] stepped to
//! its end in one call), held by a caller that looks at each cycle's record
//! and changes tunables between cycles (`skyloop.Session` in Python).
//!
//! Stepping changes nothing of what a cycle computes: a stepper stepped one
//! cycle at a time ends bit for bit where one stepped to the end in one call
//! does, because both call the same `PlantLoop::cycle` on the same pacing
//! and link. A change of a tunable between cycles k-1 and k is applied before
//! the controller processes frame k: at an activation boundary, as a
//! calibration over XCP is in the nodes.

use std::cell::Cell;

use skyloop_controller::tune::{self, TUNABLES};
use skyloop_io::record::{CycleRecord, Recorder};

use super::clock::{Clock, Monotonic};
use super::control::Unsupervised;
use super::link::{Answerer, InProcess};
use super::pacing::{Lockstep, PlantPacing, StopReason};
use super::plant_loop::{Ended, LoopFacts, PlantLoop};
use super::{Keep, Trace};
use crate::decisions::DecisionLog;
use crate::error::{Result, RunError};
use crate::{alloc_count, rt};
use skyloop_schedule::{ControllerKind, Schedule};

/// Lockstep in one process, keeping the record of the last cycle for the
/// caller to read: there is no recorder in one process, so the record is
/// kept instead of handed on.
struct Keeping {
    inner: Lockstep<Monotonic>,
    last: Cell<CycleRecord>,
}

impl PlantPacing for Keeping {
    #[inline]
    fn start(&mut self) -> (u64, i64) {
        self.inner.start()
    }
    #[inline]
    fn watch_deadline(&self, now_ns: u64) -> u64 {
        self.inner.watch_deadline(now_ns)
    }
    #[inline]
    fn pause(&self) {
        self.inner.pause()
    }
    fn waits_for_all(&self) -> bool {
        self.inner.waits_for_all()
    }
    fn deadline_passed(&self, waited_ns: u64) -> Option<StopReason> {
        self.inner.deadline_passed(waited_ns)
    }
    #[inline]
    fn record(&self, _recorder: &Recorder, r: CycleRecord) {
        self.last.set(r);
    }
    fn finish_cycle(&mut self) -> Option<StopReason> {
        self.inner.finish_cycle()
    }
    fn overruns(&self) -> u64 {
        self.inner.overruns()
    }
    fn skipped_last(&self) -> u32 {
        self.inner.skipped_last()
    }
    fn injects_delays(&self) -> bool {
        self.inner.injects_delays()
    }
}

/// A change of a tunable made between cycles.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StepperChange {
    /// The plant cycle whose frame was the first processed with it.
    pub cycle: u64,
    /// The parameter (`skyloop_controller::tune::TABLE`'s name).
    pub parameter: String,
    /// Its value before.
    pub old: f64,
    /// Its value after.
    pub new: f64,
}

/// Why a tunable cannot be set.
#[derive(Debug, Clone, PartialEq)]
pub enum TuneRefused {
    /// No tunable has this name.
    Unknown,
    /// The run's law has no such parameter.
    NotInLaw(&'static str),
    /// The value is non-finite, outside its bounds, or a switch other than 0 or 1.
    OutOfRange {
        /// The bounds.
        min: f64,
        /// The bounds.
        max: f64,
    },
}

/// The one-process loop of a schedule, stepped by its caller.
pub struct Stepper<'a> {
    schedule: &'a Schedule,
    plant: PlantLoop<'a, Monotonic>,
    pacing: Keeping,
    link: InProcess<'a>,
    with_controller: bool,
    /// Cycles run, and cycles planned.
    k: u64,
    planned: u64,
    stopped: Option<StopReason>,
    started_ns: u64,
    values: [f64; TUNABLES],
    changes: Vec<StepperChange>,
}

/// Refuses what no one-process run can be: a law on the bus, an FMU fed the true state.
pub fn check(schedule: &Schedule, kind: ControllerKind) -> Result<()> {
    if kind == ControllerKind::External {
        return Err(RunError::Unsupported { path: schedule.path.clone(), why: "law = \"external\" is an ECU on the CAN bus, which no one-process run has: use `skyloop run` (transport = \"can\")" });
    }
    if schedule.ideal_sensors && kind == ControllerKind::Fmu {
        return Err(RunError::Unsupported {
            path: schedule.path.clone(),
            why: "sensors.ideal feeds the true state to a built-in law; a virtual-ECU FMU takes sensor frames",
        });
    }
    Ok(())
}

impl<'a> Stepper<'a> {
    /// The loop of `schedule` under controller `kind`, answered by
    /// `answerer`, before its first cycle.
    pub fn new(
        schedule: &'a Schedule,
        kind: ControllerKind,
        answerer: Answerer<'a>,
    ) -> Result<Self> {
        Self::keeping(schedule, kind, answerer, Keep::Trace)
    }

    /// [`Stepper::new`], keeping what `keep` says of each cycle.
    pub fn keeping(
        schedule: &'a Schedule,
        kind: ControllerKind,
        answerer: Answerer<'a>,
        keep: Keep,
    ) -> Result<Self> {
        check(schedule, kind)?;
        let link = InProcess::new(answerer, schedule);
        let mut plant = PlantLoop::new(
            schedule,
            Monotonic,
            &Unsupervised,
            kind,
            keep,
            Recorder::off(),
            DecisionLog::none(std::path::Path::new("")),
        )?;
        let started_ns = Monotonic.now_ns();
        plant.begin();
        Ok(Stepper {
            schedule,
            plant,
            pacing: Keeping {
                inner: Lockstep::in_process(Monotonic),
                last: Cell::new(CycleRecord::default()),
            },
            link,
            with_controller: kind != ControllerKind::Passive,
            k: 0,
            planned: schedule.cycles(),
            stopped: None,
            started_ns,
            values: tune::values(&schedule.controller_params),
            changes: Vec::new(),
        })
    }

    /// The loop of `schedule` under its own controller.
    pub fn of(schedule: &'a Schedule) -> Result<Self> {
        let kind = schedule.controller;
        check(schedule, kind)?;
        let answerer =
            super::ControllerTask::new(schedule, kind)?.map_or(Answerer::Nobody, Answerer::Task);
        Self::new(schedule, kind, answerer)
    }

    /// Runs up to `n` cycles, calling `each` with every cycle's record;
    /// gives the cycles run, fewer than `n` where the run ended or stopped.
    #[inline]
    pub fn step_with(&mut self, n: u64, mut each: impl FnMut(&CycleRecord)) -> u64 {
        let mut ran = 0;
        while ran < n && self.k < self.planned && self.stopped.is_none() {
            let c = self.plant.cycle(self.k, &mut self.pacing, &mut self.link);
            if c.ran {
                self.k += 1;
                ran += 1;
                each(&self.pacing.last.get());
            }
            if c.stop.is_some() {
                self.stopped = c.stop;
            }
        }
        ran
    }

    /// Runs up to `n` cycles; gives the cycles run.
    #[inline]
    pub fn step(&mut self, n: u64) -> u64 {
        self.step_with(n, |_| {})
    }

    /// Cycles run so far.
    pub fn cycle(&self) -> u64 {
        self.k
    }

    /// Cycles the schedule plans.
    pub fn planned(&self) -> u64 {
        self.planned
    }

    /// Why the loop stopped before its planned end, if it did.
    pub fn stopped(&self) -> Option<String> {
        self.stopped.map(StopReason::describe)
    }

    /// Whether a signal (Ctrl-C) stopped the loop. The process's stop request
    /// stays set, so that whoever runs more (a suite's next case) stops too;
    /// a caller that goes on after it (a Python session) clears it itself.
    pub fn stopped_by_signal(&self) -> bool {
        self.stopped == Some(StopReason::Signal)
    }

    /// The record of the last cycle run (all zeros before the first).
    #[inline]
    pub fn last(&self) -> CycleRecord {
        self.pacing.last.get()
    }

    /// Tunable `name`'s value as the controller now holds it: a
    /// `tunable.*` stimulus's where its window held the last frame processed,
    /// else the schedule's or the last set.
    pub fn tunable(&self, name: &str) -> Option<f64> {
        let i = tune::index(name)?;
        let driven = self
            .k
            .checked_sub(1)
            .and_then(|k| crate::calibrate::stimulus::driven_value(self.schedule, i, k));
        Some(driven.unwrap_or(self.values[i]))
    }

    /// Sets tunable `name` to `value` from the next cycle's frame on, within
    /// the bounds the XCP slave enforces; the change is kept with its cycle.
    pub fn tune(&mut self, name: &str, value: f64) -> std::result::Result<(), TuneRefused> {
        let i = tune::index(name).ok_or(TuneRefused::Unknown)?;
        if !self.with_controller || !crate::calibrate::writable(self.schedule, i) {
            return Err(TuneRefused::NotInLaw(self.schedule.controller.name()));
        }
        tune::check(i, value, self.schedule.calibration.damper.current_max_a).map_err(|e| {
            TuneRefused::OutOfRange {
                min: e.min,
                max: e.max,
            }
        })?;
        let old = self.values[i];
        if value.to_bits() == old.to_bits() {
            return Ok(());
        }
        if !self.link.tune(i, value) {
            return Err(TuneRefused::NotInLaw(self.schedule.controller.name()));
        }
        self.values[i] = value;
        self.changes.push(StepperChange {
            cycle: self.k,
            parameter: tune::TABLE[i].name.into(),
            old,
            new: value,
        });
        Ok(())
    }

    /// Every change of a tunable made, in order.
    pub fn changes(&self) -> &[StepperChange] {
        &self.changes
    }

    /// Ends the loop where it is: what it ended with, and the link.
    pub(crate) fn finish(mut self) -> (Ended, InProcess<'a>) {
        let end = self.plant.end_loop(self.k, self.stopped, &self.pacing);
        alloc_count::unwatch();
        let facts = LoopFacts {
            sched_policy: rt::SchedPolicy::default(),
            notes: Vec::new(),
            allocations: (0, 0),
            loop_started_ns: self.started_ns,
            loop_ended_ns: Monotonic.now_ns(),
            cpu_s: 0.0,
            can: None,
            can_messages: None,
            can_frames_dropped: 0,
            residual_changes: None,
        };
        (self.plant.finish(end, facts), self.link)
    }

    /// Ends the loop where it is, as `skyloop simulate` ends: its trace, with
    /// the ride figures and how it stopped.
    pub fn finish_trace(self) -> Trace {
        let (ended, link) = self.finish();
        let mut trace = ended.trace.unwrap_or_default();
        let r = ended.result;
        trace.cycles = r.cycles;
        trace.failsafe_cycles = r.controller_failsafe_cycles;
        trace.non_finite = ended.non_finite;
        trace.model_error = r
            .model_error
            .or_else(|| link.failure().map(|(k, e)| format!("cycle {k}: {e}")));
        trace.ride = r.ride;
        trace
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyloop_schedule::Override;

    fn schedule(duration_s: f64) -> Schedule {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../schedules/ride_grade_b_80kmh.toml");
        let set = format!("duration_s={duration_s}")
            .parse::<Override>()
            .unwrap();
        Schedule::resolve(&path, &[set], None).unwrap().schedule
    }

    /// The nodes' loop run whole ([`PlantLoop::run_loop`]) on the in-process link.
    fn run_whole(s: &Schedule) -> Trace {
        let task = super::super::ControllerTask::new(s, s.controller)
            .unwrap()
            .unwrap();
        let mut link = InProcess::new(Answerer::Task(task), s);
        let mut plant = PlantLoop::new(
            s,
            Monotonic,
            &Unsupervised,
            s.controller,
            Keep::Trace,
            Recorder::off(),
            DecisionLog::none(std::path::Path::new("")),
        )
        .unwrap();
        let end = plant.run_loop(&mut Lockstep::in_process(Monotonic), &mut link, s.cycles());
        alloc_count::unwatch();
        let facts = LoopFacts {
            sched_policy: rt::SchedPolicy::default(),
            notes: Vec::new(),
            allocations: (0, 0),
            loop_started_ns: 0,
            loop_ended_ns: 0,
            cpu_s: 0.0,
            can: None,
            can_messages: None,
            can_frames_dropped: 0,
            residual_changes: None,
        };
        let ended = plant.finish(end, facts);
        let mut trace = ended.trace.unwrap();
        trace.ride = ended.result.ride;
        trace
    }

    #[test]
    fn stepped_one_cycle_at_a_time_the_loop_ends_where_the_nodes_loop_run_whole_ends() {
        let s = schedule(1.0);
        let whole = run_whole(&s);
        let mut stepper = Stepper::of(&s).unwrap();
        let mut roll = Vec::new();
        while stepper.step_with(1, |r| roll.push(r.state.roll_rad)) == 1 {}
        assert_eq!(stepper.cycle(), 1000);
        let stepped = stepper.finish_trace();
        assert_eq!(stepped.ride, whole.ride);
        // Every cycle's record is the state the trace kept of it.
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&roll), bits(&whole.roll_rad));
        assert_eq!(bits(&stepped.roll_rad), bits(&whole.roll_rad));
    }

    #[test]
    fn a_tunable_is_refused_outside_its_bounds_and_a_change_shows_in_the_ride() {
        let s = schedule(0.5);
        let mut stepper = Stepper::of(&s).unwrap();
        stepper.step(100);
        let name = "failsafe.passive_current_a";
        let max_a = s.calibration.damper.current_max_a;
        assert_eq!(
            stepper.tune(name, f64::NAN),
            Err(TuneRefused::OutOfRange {
                min: 0.0,
                max: max_a
            })
        );
        assert_eq!(stepper.tune("nobody.knows", 1.0), Err(TuneRefused::Unknown));
        let gain = tune::TABLE
            .iter()
            .find(|t| t.name.starts_with("skyhook.") || t.name.starts_with("nnpid."))
            .unwrap()
            .name;
        let (min, max) = tune::bounds(tune::index(gain).unwrap(), max_a);
        let was = stepper.tunable(gain).unwrap();
        let new = if was * 2.0 <= max {
            was * 2.0
        } else {
            (was + min) / 2.0
        };
        stepper.tune(gain, new).unwrap();
        assert_eq!(stepper.changes()[0].cycle, 100);
        stepper.step(u64::MAX);
        let tuned = stepper.finish_trace();
        let plain = super::super::simulate(&s, s.controller, None).unwrap();
        // The first hundred cycles equal, the change acting after them.
        assert_eq!(tuned.roll_rad[..101], plain.roll_rad[..101]);
        assert_ne!(tuned.ride, plain.ride);
    }

    /// The sky-hook ride schedule, `duration_s` long, with `extra` appended
    /// and `set` applied.
    fn ride_with(duration_s: f64, extra: &str, set: &[&str]) -> Schedule {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../schedules/ride_grade_b_80kmh.toml");
        let text = std::fs::read_to_string(&path).unwrap() + "\n" + extra;
        let mut overrides: Vec<Override> = vec![
            format!("duration_s={duration_s}").parse().unwrap(),
            "controller.law=\"skyhook\"".parse().unwrap(),
        ];
        overrides.extend(set.iter().map(|o| o.parse::<Override>().unwrap()));
        Schedule::resolve_text(&path, &text, &overrides, None)
            .unwrap()
            .schedule
    }

    const SKY: &str = "skyhook.c_sky_ns_per_m";

    /// A sky-hook coefficient step, `window` its keys.
    fn sky_step(window: &str, value: f64) -> String {
        format!("[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.{SKY}\"\n{window}value = {value:?}\n")
    }

    /// The whole run stepped, with `set` (cycle, value) of the sky-hook
    /// coefficient made between cycles as a session makes them.
    fn stepped(s: &Schedule, set: &[(u64, f64)]) -> (Trace, Vec<StepperChange>) {
        let mut stepper = Stepper::of(s).unwrap();
        for &(k, v) in set {
            stepper.step(k - stepper.cycle());
            stepper.tune(SKY, v).unwrap();
        }
        stepper.step(u64::MAX);
        let changes = stepper.changes().to_vec();
        (stepper.finish_trace(), changes)
    }

    fn same_run(a: &Trace, b: &Trace) {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(a.ride, b.ride);
        assert_eq!(bits(&a.roll_rad), bits(&b.roll_rad));
        assert_eq!(bits(&a.heave_accel_mps2), bits(&b.heave_accel_mps2));
        let flat = |v: &[[f64; 4]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(flat(&a.current_a), flat(&b.current_a));
    }

    #[test]
    fn a_tunable_step_over_the_whole_run_equals_its_value_in_the_schedule() {
        let driven = ride_with(2.5, &sky_step("", 3000.0), &[]);
        let set = ride_with(2.5, "", &["controller.skyhook.c_sky_ns_per_m=3000.0"]);
        let plain = ride_with(2.5, "", &[]);
        assert_eq!(tune::values(&plain.controller_params)[0], 6000.0);
        let (a, changes) = stepped(&driven, &[]);
        let (b, _) = stepped(&set, &[]);
        same_run(&a, &b);
        assert!(changes.is_empty(), "a stimulus is no session change");
        assert_ne!(a.ride, stepped(&plain, &[]).0.ride);
    }

    #[test]
    fn a_tunable_step_from_a_cycle_on_equals_setting_it_there() {
        let driven = ride_with(3.0, &sky_step("start_cycle = 2000\n", 3000.0), &[]);
        let plain = ride_with(3.0, "", &[]);
        let (a, _) = stepped(&driven, &[]);
        let (b, _) = stepped(&plain, &[(2000, 3000.0)]);
        same_run(&a, &b);
        let (c, _) = stepped(&plain, &[]);
        assert_eq!(a.roll_rad[..2001], c.roll_rad[..2001]);
        assert_ne!(a.ride, c.ride);
    }

    #[test]
    fn a_window_that_ends_gives_the_tunable_back_and_wins_over_a_set_inside_it() {
        let window = "start_cycle = 1000\nend_cycle = 2000\n";
        let driven = ride_with(2.5, &sky_step(window, 3000.0), &[]);
        let plain = ride_with(2.5, "", &[]);
        // As reported: the stimulus's inside, the schedule's after.
        let mut stepper = Stepper::of(&driven).unwrap();
        let mut seen = Vec::new();
        for k in [999, 1000, 1001, 1999, 2000, 2001] {
            stepper.step(k - stepper.cycle());
            seen.push(stepper.tunable(SKY).unwrap());
        }
        assert_eq!(seen, [6000.0, 6000.0, 3000.0, 3000.0, 3000.0, 6000.0]);
        // As ridden: set at the window's edges, by hand.
        let (a, _) = stepped(&driven, &[]);
        let (b, _) = stepped(&plain, &[(1000, 3000.0), (2000, 6000.0)]);
        same_run(&a, &b);
        // A set inside the window waits for its end; one after it holds.
        let (c, changes) = stepped(&driven, &[(1500, 4500.0)]);
        let (d, _) = stepped(&plain, &[(1000, 3000.0), (2000, 4500.0)]);
        same_run(&c, &d);
        assert_eq!(
            changes,
            [StepperChange {
                cycle: 1500,
                parameter: SKY.into(),
                old: 6000.0,
                new: 4500.0
            }]
        );
        assert_ne!(a.ride, c.ride);
    }
}

//! Each deadline miss given its cause, from what the two nodes timed
//! (`plant.timing`, `controller.decisions`), after the run: nothing of it
//! runs in the loops, and replay, reading the same files, gives the same
//! attribution.
//!
//! A miss is the step k where the command answering frame j = k - 1 had not
//! been taken up. Its *lateness* is how long after step k's start the
//! command came (without end when it never came). The path from frame to
//! take-up has four stages, each timed: the plant's wake-up and work up to the
//! frame, the controller's wake-up, its work up to the send, and the
//! delivery to the plant. A stage's *excess* is its time over its median in
//! the same run, an injected delay taken out. The cause is the first of these
//! that holds:
//!
//! 0. `injected`, first of all where the schedule faulted the frame's own CAN
//!    messages (dropped, delayed, garbled, bus-off) by at least the lateness;
//! 1. `plant_wake`: the plant's excess alone is the lateness;
//! 2. `controller_wake`: the controller's wake-up excess is (or it woke so late
//!    that it skipped the frame's period);
//! 3. `controller_exec`: its work's excess is (or its previous activation ran
//!    into the frame's period);
//! 4. `link`: the delivery's excess is, the plant's own absence from the link
//!    included (on CAN also a frame the link refused);
//! 5. `peer_stopped`: the controller made no activation for the frame and none
//!    after it (killed, stalled, or an ECU gone quiet);
//! 6. `injected`: an `[[inject]]` delay or a CAN fault of the schedule is;
//! 7. the stages' excesses together, each the machine's or the schedule's, are:
//!    the largest of them;
//! 8. `unexplained`: none of these. Nothing the machine did explains the miss,
//!    so skyloop's own pacing, link or slot is to blame.
//!
//! Besides, every cycle's *unexplained time* is what its path spent where no
//! wake-up and no execution is measured: from the frame ready to its
//! publication, and from the controller's send to the plant's last look at
//! the link that did not yet see the command. Both are a few microseconds on
//! any machine; a regression of skyloop's own publication or link shows in
//! them at once.

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::decisions::{self, ControllerDecision, PlantDecision, PlantTiming, NONE};
use crate::timing::{Hist, Stats};
use skyloop_schedule::{ControllerKind, Delay, Mode, Schedule, Trigger};

/// Deadline misses by cause (`timing.misses_by_cause`); they add up to the total.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissCauses {
    /// The plant woke late (or was kept from running) beyond its slack.
    pub plant_wake: u64,
    /// The controller woke late.
    pub controller_wake: u64,
    /// The controller's execution overran what the period left it.
    pub controller_exec: u64,
    /// The link delivered late (or refused the command's frame, on CAN).
    pub link: u64,
    /// The peer stopped: no activation for the frame and none after it.
    pub peer_stopped: u64,
    /// A delay or a CAN fault the schedule injected.
    pub injected: u64,
    /// Nothing the machine or the schedule did: skyloop's own doing.
    pub unexplained: u64,
}

/// One cause of [`MissCauses`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// See [`MissCauses::plant_wake`].
    PlantWake,
    /// See [`MissCauses::controller_wake`].
    ControllerWake,
    /// See [`MissCauses::controller_exec`].
    ControllerExec,
    /// See [`MissCauses::link`].
    Link,
    /// See [`MissCauses::peer_stopped`].
    PeerStopped,
    /// See [`MissCauses::injected`].
    Injected,
    /// See [`MissCauses::unexplained`].
    Unexplained,
}

impl Cause {
    /// Its name, as the summary writes it.
    pub fn name(self) -> &'static str {
        match self {
            Cause::PlantWake => "plant_wake",
            Cause::ControllerWake => "controller_wake",
            Cause::ControllerExec => "controller_exec",
            Cause::Link => "link",
            Cause::PeerStopped => "peer_stopped",
            Cause::Injected => "injected",
            Cause::Unexplained => "unexplained",
        }
    }
}

impl MissCauses {
    /// All of them.
    pub fn total(&self) -> u64 {
        self.plant_wake
            + self.controller_wake
            + self.controller_exec
            + self.link
            + self.peer_stopped
            + self.injected
            + self.unexplained
    }

    fn count(&mut self, c: Cause) {
        *match c {
            Cause::PlantWake => &mut self.plant_wake,
            Cause::ControllerWake => &mut self.controller_wake,
            Cause::ControllerExec => &mut self.controller_exec,
            Cause::Link => &mut self.link,
            Cause::PeerStopped => &mut self.peer_stopped,
            Cause::Injected => &mut self.injected,
            Cause::Unexplained => &mut self.unexplained,
        } += 1;
    }
}

/// A miss: the step it was judged at, and its cause.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Miss {
    /// The plant cycle whose step found no answer.
    pub cycle: u64,
    /// Why.
    pub cause: Cause,
}

/// What the attribution gives.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Attribution {
    /// The misses by cause.
    pub causes: MissCauses,
    /// Every miss, in cycle order.
    pub misses: Vec<Miss>,
    /// Each cycle's unexplained time (us).
    pub unexplained_us: Stats,
}

/// The file in a run folder that lists every miss with its cause.
pub const MISSES_FILE: &str = "misses.json";

/// The attribution of the run in `dir`, run from `schedule`: from its
/// `plant.decisions`, `plant.timing` and `controller.decisions`. A file that
/// cannot be read is an error naming it.
pub fn of_dir(dir: &Path, schedule: &Schedule) -> Result<Attribution, String> {
    let plant = decisions::read::<PlantDecision>(&dir.join(decisions::PLANT_FILE))?;
    let timing = decisions::read::<PlantTiming>(&dir.join(decisions::TIMING_FILE))?;
    let controller = match schedule.controller {
        ControllerKind::Passive | ControllerKind::External => Vec::new(),
        _ => decisions::read::<ControllerDecision>(&dir.join(decisions::CONTROLLER_FILE))?,
    };
    Ok(attribute(schedule, &plant, &timing, &controller))
}

/// The most misses `misses.json` lists; the rest are counted.
const MAX_LISTED: usize = 100_000;

/// Writes `misses.json`: the causes, and each miss with its cause (the first
/// 100 000, the others counted as `unlisted`).
pub fn write(path: &Path, a: &Attribution) -> crate::error::Result<()> {
    crate::node::write_result(path, &a.file())
}

/// What `misses.json` holds.
#[derive(Serialize)]
pub struct MissesFile<'a> {
    causes: MissCauses,
    misses: &'a [Miss],
    unlisted: usize,
}

impl Attribution {
    /// The contents of `misses.json`, for whichever writer writes it.
    pub fn file(&self) -> MissesFile<'_> {
        let listed = &self.misses[..self.misses.len().min(MAX_LISTED)];
        MissesFile {
            causes: self.causes,
            misses: listed,
            unlisted: self.misses.len() - listed.len(),
        }
    }
}

/// The median of `v` (0 for none).
fn median(mut v: Vec<i64>) -> i64 {
    if v.is_empty() {
        return 0;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable(mid).1
}

fn known(x: i32) -> Option<i64> {
    (x != PlantTiming::UNKNOWN).then_some(x as i64)
}

/// The normal time of each stage: its median over the run.
struct Normal {
    plant_ns: i64,
    controller_wake_ns: i64,
    controller_work_ns: i64,
    delivery_ns: i64,
}

/// The attribution of a run's misses from its decisions and timing.
pub fn attribute(
    schedule: &Schedule,
    plant: &[PlantDecision],
    timing: &[PlantTiming],
    controller: &[ControllerDecision],
) -> Attribution {
    let rt = &schedule.realtime;
    let n = plant.len().min(timing.len());
    // The controller's activation for each frame, by the frame's number as the
    // link gives it (modulo 65536 on classic CAN: the nearest in time then).
    let mut by_frame: HashMap<u64, Vec<usize>> = HashMap::new();
    for (i, d) in controller.iter().enumerate() {
        if d.fresh {
            by_frame.entry(d.frame_cycle).or_default().push(i);
        }
    }
    let wraps = controller.iter().any(|d| d.frame_cycle < 65536)
        && n > 65536
        && !controller.iter().any(|d| d.frame_cycle >= 65536);
    let activation = |j: usize| -> Option<&ControllerDecision> {
        let key = if wraps { j as u64 % 65536 } else { j as u64 };
        let t = timing[j].planned_ns;
        by_frame
            .get(&key)?
            .iter()
            .map(|&i| &controller[i])
            .min_by_key(|d| d.planned_ns.abs_diff(t))
    };
    // Each frame's take-up: the first command answering it.
    let mut taken: Vec<Option<(usize, usize)>> = vec![None; n];
    for (k, t) in timing.iter().enumerate().take(n) {
        for (i, u) in t
            .taken
            .iter()
            .enumerate()
            .take((t.take_ups as usize).min(2))
        {
            if let Some(slot) = taken.get_mut(u.answers as usize) {
                slot.get_or_insert((k, i));
            }
        }
    }
    let abs = |k: usize, off: i32| known(off).map(|o| timing[k].planned_ns as i64 + o);
    let delivery = |j: usize| -> Option<(i64, i64)> {
        // (explained, unexplained) delivery of frame j's answer; its send time
        // from the command, or (on CAN, whose frames carry none) from the activation.
        let (k, i) = taken[j]?;
        let u = &timing[k].taken[i];
        // The first send of an answer to j counts: a later activation may
        // have answered it again, and the plant have taken that one.
        let first = activation(j)
            .filter(|a| a.sent_ns != NONE)
            .map(|a| a.sent_ns as i64);
        let sent = match (abs(k, u.sent), first) {
            (Some(s), Some(f)) => s.min(f),
            (s, f) => s.or(f)?,
        };
        let (taken_at, looked) = (abs(k, u.taken)?, abs(k, u.looked));
        let blind = looked.map_or(0, |l| (l - sent).max(0));
        Some(((taken_at - sent - blind).max(0), blind))
    };
    let plant_ns = |j: usize| -> Option<i64> {
        let t = &timing[j];
        Some(known(t.ready)? - Delay::at(&rt.plant_delays, j as u64) as i64)
    };
    // How late an activation started on its frame: its wake-up latency, and
    // the time it was kept from running while its frame was already there.
    // A time-triggered activation waits for its frame until the period's
    // margin; one that gave up later than that was kept from running.
    let wait_ns = rt
        .controller
        .period_ns
        .saturating_sub(rt.controller.phase_ns)
        .saturating_sub(crate::closed_loop::controller_loop::FRAME_WAIT_MARGIN_NS)
        as i64;
    let started_late = |d: &ControllerDecision| -> i64 {
        let woke_late = d.woke_ns as i64 - d.planned_ns as i64;
        if d.made_do {
            return woke_late + (d.frame_ns as i64 - d.woke_ns as i64 - wait_ns).max(0);
        }
        let published = (!wraps && !d.made_do)
            .then(|| timing.get(d.frame_cycle as usize))
            .flatten()
            .and_then(|t| known(t.published).map(|o| t.planned_ns as i64 + o));
        let away = published.map_or(0, |p| {
            (d.frame_ns as i64 - (d.woke_ns as i64).max(p)).max(0)
        });
        woke_late + away
    };
    let normal = Normal {
        plant_ns: median((0..n).filter_map(plant_ns).collect()),
        controller_wake_ns: median(controller.iter().map(started_late).collect()),
        controller_work_ns: median(
            controller
                .iter()
                .filter(|d| d.sent_ns != NONE)
                .map(|d| work_ns(d, rt))
                .collect(),
        ),
        delivery_ns: median((0..n).filter_map(|j| delivery(j).map(|d| d.0)).collect()),
    };
    let mut unexplained = Hist::new();
    for j in 0..n {
        let t = &timing[j];
        let (Some(ready), Some(published)) = (known(t.ready), known(t.published)) else {
            continue;
        };
        let blind = delivery(j).map_or(0, |d| d.1);
        unexplained.record_ns((published - ready).max(0) + blind);
    }
    let mut out = Attribution {
        unexplained_us: if schedule.run.mode == Mode::Realtime {
            unexplained.stats_us()
        } else {
            Stats::default()
        },
        ..Attribution::default()
    };
    let last_activation_ns = controller.iter().map(|d| d.planned_ns).max();
    // The activation planned for frame j's period, whatever frame it took.
    let half_period = rt.controller.period_ns / 2;
    let due = |j: usize| -> Option<&ControllerDecision> {
        let at = timing[j].planned_ns + rt.controller.phase_ns;
        let i = controller.partition_point(|d| d.planned_ns + half_period < at);
        controller
            .get(i)
            .filter(|d| d.planned_ns <= at + half_period)
    };
    for k in 1..n {
        if !plant[k].has(PlantDecision::DEADLINE_MISS) {
            continue;
        }
        let j = k - 1;
        let cause = cause_of(
            &Frame {
                j,
                timing,
                activation: activation(j),
                taken: taken[j].and_then(|(k, i)| abs(k, timing[k].taken[i].taken)),
                delivery: delivery(j),
                refused: plant[k..n.min(k + 3)]
                    .iter()
                    .any(|d| d.has(PlantDecision::BAD_FRAMES)),
                last_activation_ns,
                due: due(j),
                started_late: &started_late,
                previous: controller.iter().rev().find(|d| {
                    d.planned_ns + half_period < timing[j].planned_ns + rt.controller.phase_ns
                }),
                plant_ns: plant_ns(j),
            },
            schedule,
            &normal,
        );
        out.causes.count(cause);
        out.misses.push(Miss {
            cycle: k as u64,
            cause,
        });
    }
    out
}

/// An activation's work: from having its frame to its send, an injected delay taken out.
fn work_ns(d: &ControllerDecision, rt: &skyloop_schedule::Realtime) -> i64 {
    d.sent_ns as i64
        - d.frame_ns.max(d.woke_ns) as i64
        - Delay::at(&rt.controller_delays, d.task_cycle) as i64
}

/// What is known of the frame whose answer was missed.
struct Frame<'a> {
    j: usize,
    timing: &'a [PlantTiming],
    /// The controller's activation that processed it.
    activation: Option<&'a ControllerDecision>,
    /// When its answer was taken up (ns), if ever.
    taken: Option<i64>,
    /// Its answer's delivery, explained and unexplained (ns).
    delivery: Option<(i64, i64)>,
    /// The plant's link refused command frames around the miss.
    refused: bool,
    /// The controller's last activation (its planned time).
    last_activation_ns: Option<u64>,
    /// The controller's activation planned for the frame's period.
    due: Option<&'a ControllerDecision>,
    /// How late an activation started on its frame (ns).
    started_late: &'a dyn Fn(&ControllerDecision) -> i64,
    /// The controller's last activation before the frame's period.
    previous: Option<&'a ControllerDecision>,
    /// The plant's time up to the frame ready, an injected delay taken out.
    plant_ns: Option<i64>,
}

fn cause_of(f: &Frame<'_>, schedule: &Schedule, normal: &Normal) -> Cause {
    let rt = &schedule.realtime;
    let j = f.j;
    let step_ns = f
        .timing
        .get(j + 1)
        .map_or(0, |t| t.planned_ns as i64 + known(t.woke).unwrap_or(0));
    // Never taken up: as late as its send made it (a newer command took its
    // place), or without end when it was sent in time and lost.
    let sent_late = f
        .activation
        .filter(|a| a.sent_ns != NONE)
        .map(|a| a.sent_ns as i64 + normal.delivery_ns - step_ns)
        .filter(|&l| l > 0);
    let late = match f.taken {
        Some(t) => (t - step_ns).max(1),
        None => sent_late.unwrap_or(i64::MAX),
    };
    let injected_plant = Delay::at(&rt.plant_delays, j as u64) as i64;
    let injected_controller = f
        .activation
        .map_or(0, |a| Delay::at(&rt.controller_delays, a.task_cycle) as i64);
    // A CAN fault on the frame's messages: its delay, or without end for a
    // frame lost or garbled.
    let on_frame =
        |x: &&skyloop_schedule::CanFault| (x.from_cycle..=x.to_cycle + 1).contains(&(j as u64));
    let can_fault = schedule.can.faults.iter().any(|x| on_frame(&x));
    let injected_can = schedule
        .can
        .faults
        .iter()
        .filter(on_frame)
        .map(|x| match x.kind {
            skyloop_schedule::CanFaultKind::Delay(ns) => ns as i64,
            _ => i64::MAX / 4,
        })
        .max()
        .unwrap_or(0);
    if injected_can >= late {
        // The schedule faulted this very frame's messages: that comes first.
        return Cause::Injected;
    }
    let plant_excess = f.plant_ns.map_or(0, |p| p - normal.plant_ns);
    if plant_excess >= late {
        return Cause::PlantWake;
    }
    let Some(a) = f.activation else {
        // No activation took the frame.
        if f.last_activation_ns
            .is_none_or(|t| t < f.timing[j].planned_ns)
        {
            return Cause::PeerStopped;
        }
        if let Some(d) = f.due {
            // It woke for the frame's period, but too late to answer it in time: it took a newer frame.
            if d.woke_ns as i64 > step_ns - normal.controller_work_ns - normal.delivery_ns {
                return Cause::ControllerWake;
            }
            if d.made_do && injected_plant > 0 {
                return Cause::Injected;
            }
            if d.made_do && plant_excess > 0 {
                // The frame came after the controller stopped waiting for it.
                return Cause::PlantWake;
            }
        } else if let Some(p) = f.previous {
            // It skipped the frame's period: whichever of its wake-up and work ran into it.
            let late_start = (f.started_late)(p) - normal.controller_wake_ns;
            let work = if p.sent_ns == NONE {
                0
            } else {
                work_ns(p, rt) - normal.controller_work_ns
            };
            let injected = Delay::at(&rt.controller_delays, p.task_cycle) as i64;
            if late_start > 0 && late_start >= work && late_start >= injected {
                return Cause::ControllerWake;
            }
            if work > 0 && work >= injected {
                return Cause::ControllerExec;
            }
            if injected > 0 {
                return Cause::Injected;
            }
        }
        if schedule.realtime.controller_trigger == Trigger::Time && plant_excess > 0 {
            // The frame came after the controller stopped waiting for it.
            return Cause::PlantWake;
        }
        if injected_plant > 0 || injected_controller > 0 || can_fault {
            return Cause::Injected;
        }
        return Cause::Unexplained;
    };
    let wake_excess = (f.started_late)(a) - normal.controller_wake_ns;
    if wake_excess >= late {
        return Cause::ControllerWake;
    }
    let work_excess = if a.sent_ns == NONE {
        0
    } else {
        work_ns(a, rt) - normal.controller_work_ns
    };
    if work_excess >= late {
        return Cause::ControllerExec;
    }
    let delivery_excess = f
        .delivery
        .map_or(0, |d| d.0 - normal.delivery_ns - injected_can.min(d.0));
    if delivery_excess >= late || (f.taken.is_none() && f.refused) {
        return Cause::Link;
    }
    let injected = injected_plant + injected_controller + injected_can;
    if injected >= late || (f.taken.is_none() && can_fault) {
        return Cause::Injected;
    }
    let parts = [
        (plant_excess, Cause::PlantWake),
        (wake_excess, Cause::ControllerWake),
        (work_excess, Cause::ControllerExec),
        (delivery_excess, Cause::Link),
        (injected, Cause::Injected),
    ];
    let sum: i64 = parts.iter().map(|p| p.0.max(0)).sum();
    if sum >= late {
        return parts
            .iter()
            .max_by_key(|p| p.0)
            .map_or(Cause::Unexplained, |p| p.1);
    }
    Cause::Unexplained
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schedule() -> Schedule {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/ride_grade_b_80kmh.toml");
        let mut s = Schedule::resolve(&path, &["duration_s=0.2".parse().unwrap()], None)
            .unwrap()
            .schedule;
        s.run.mode = Mode::Realtime;
        s
    }

    const PERIOD: u64 = 1_000_000;
    const T0: u64 = 1_000_000_000;

    /// A healthy 1 kHz run of `n` cycles: the plant wakes 10 us late, its frame
    /// ready 30 us later and out 2 us after; the controller wakes 200 us in,
    /// 10 us late, sends 20 us after, and the plant takes the command 5 us later.
    fn healthy(
        n: usize,
    ) -> (
        Vec<PlantDecision>,
        Vec<PlantTiming>,
        Vec<ControllerDecision>,
    ) {
        let mut plant = vec![PlantDecision::empty(); n];
        let mut timing = Vec::new();
        let mut controller = Vec::new();
        for j in 0..n as u64 {
            let planned = T0 + j * PERIOD;
            let mut t = PlantTiming {
                planned_ns: planned,
                woke: 10_000,
                ready: 40_000,
                published: 42_000,
                ..PlantTiming::default()
            };
            let c = ControllerDecision {
                task_cycle: j,
                frame_cycle: j,
                fresh: true,
                link_ok: true,
                planned_ns: planned + 200_000,
                woke_ns: planned + 210_000,
                frame_ns: planned + 210_000,
                sent_ns: planned + 230_000,
                ..ControllerDecision::default()
            };
            t.take_up(j, planned + 235_000, planned + 234_000, c.sent_ns);
            timing.push(t);
            controller.push(c);
        }
        plant[0] = PlantDecision::empty();
        (plant, timing, controller)
    }

    /// Frame `j`'s answer taken up `late_ns` after step j+1 began.
    fn answer_late(
        timing: &mut [PlantTiming],
        plant: &mut [PlantDecision],
        j: usize,
        sent_ns: u64,
        late_ns: u64,
    ) {
        let step = timing[j + 1].planned_ns + 10_000;
        timing[j].take_ups = 0;
        let t = &mut timing[j + 1];
        let mut other = t.taken[0];
        t.take_ups = 0;
        t.take_up(j as u64, step + late_ns, step + late_ns - 1_000, sent_ns);
        other.answers = j as u64 + 1;
        t.taken[1] = other;
        t.take_ups = 2;
        plant[j + 1].flags |= PlantDecision::DEADLINE_MISS;
    }

    #[test]
    fn a_healthy_run_has_no_miss_and_a_few_microseconds_unexplained() {
        let (p, t, c) = healthy(200);
        let a = attribute(&schedule(), &p, &t, &c);
        assert_eq!(a.causes.total(), 0);
        // 2 us publication; the plant's look before the take-up came after the send: 4 us blind.
        assert!(
            (a.unexplained_us.p99 - 6.0).abs() < 0.1,
            "{:?}",
            a.unexplained_us
        );
    }

    #[test]
    fn each_stage_that_ran_late_is_the_cause_of_its_miss() {
        let s = schedule();
        let (mut p, mut t, mut c) = healthy(200);
        // Plant: woke 1.2 ms late at frame 50, its answer 300 us after step 51.
        t[50].woke = 1_210_000;
        t[50].ready = 1_240_000;
        t[50].published = 1_242_000;
        answer_late(&mut t, &mut p, 50, T0 + 50 * PERIOD + 1_300_000, 300_000);
        // Controller woke 900 us late for frame 80.
        c[80].woke_ns += 900_000;
        c[80].frame_ns += 900_000;
        c[80].sent_ns += 900_000;
        answer_late(&mut t, &mut p, 80, c[80].sent_ns, 150_000);
        // Its work took 1 ms for frame 110.
        c[110].sent_ns += 1_000_000;
        answer_late(&mut t, &mut p, 110, c[110].sent_ns, 240_000);
        // The controller sent on time for frame 140, the plant never took it up (a slot lost it).
        t[140].take_ups = 0;
        p[141].flags |= PlantDecision::DEADLINE_MISS;
        // Its work took 2.5 ms for frame 170, and a newer command took the answer's place.
        c[170].sent_ns += 2_500_000;
        t[170].take_ups = 0;
        p[171].flags |= PlantDecision::DEADLINE_MISS;
        let a = attribute(&s, &p, &t, &c);
        let causes: Vec<(u64, &str)> = a.misses.iter().map(|m| (m.cycle, m.cause.name())).collect();
        assert_eq!(
            causes,
            [
                (51, "plant_wake"),
                (81, "controller_wake"),
                (111, "controller_exec"),
                (141, "unexplained"),
                (171, "controller_exec")
            ]
        );
        assert_eq!(a.causes.total(), 5);
    }

    #[test]
    fn an_injected_delay_is_the_cause_and_a_controller_that_ended_stopped() {
        let mut s = schedule();
        s.realtime.controller_delays = vec![Delay {
            extra_ns: 900_000,
            from_cycle: 30,
            to_cycle: 30,
        }];
        let (mut p, mut t, mut c) = healthy(200);
        c[30].sent_ns += 900_000;
        answer_late(&mut t, &mut p, 30, c[30].sent_ns, 140_000);
        // The controller is gone from frame 150 on.
        c.truncate(150);
        for tj in t.iter_mut().skip(150) {
            tj.take_ups = 0;
        }
        for d in p.iter_mut().skip(151) {
            d.flags |= PlantDecision::DEADLINE_MISS;
        }
        let a = attribute(&s, &p, &t, &c);
        assert_eq!(
            a.misses[0],
            Miss {
                cycle: 31,
                cause: Cause::Injected
            }
        );
        assert_eq!(a.causes.peer_stopped, 49);
        assert_eq!(a.causes.unexplained, 0);
    }
}

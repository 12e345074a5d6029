//! A run again, offline, in one process, bit for bit: the plant task and the
//! controller task of the run's resolved schedule, stepped in the order the
//! run's decisions say timing put them in ([`crate::decisions`]).
//!
//! What a clock decided in the run is read, never re-decided: which command
//! the plant latched before each step (or none: held, or the fail-safe),
//! whether the link had refused frames, and which frame each controller
//! activation processed, fresh or again. Everything else is computed again:
//! the plant, its sensors, the bus's encoding on CAN (with the schedule's
//! faults), the controller, the command slot. Each cycle is checked against
//! the digests the run wrote, so a replay that leaves its run says where.
//!
//! Realtime anomalies (a miss, an overrun, a kill) can so be studied offline,
//! with the same schedule and any tool that reads a run folder.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use skyloop_core::channel::SensorFrame;
use skyloop_io::can::e2e::{LinkCounters, Sequence};
use skyloop_io::can::protocol::SensorAssembly;
use skyloop_io::can::socket::Received;
use skyloop_io::messages::{CommandMsg, SensorMsg};

use crate::can_wire::{sensor_frame, CanWire};
use crate::closed_loop::{
    command_msg, controller_input, input_hash, CommandSlot, ControllerTask, PlantTask, Trace,
};
use crate::decisions::{
    self, hash_f64, ControllerDecision, PlantDecision, TakenCommand, CAN_TAG, NONE,
};
use crate::error::{Result, RunError};
use crate::ride::Ride;
use skyloop_schedule::{ControllerKind, Schedule, Transport, RESOLVED_FILE};

/// What a replay gives: the run's figures computed again.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReplaySummary {
    /// The run folder replayed.
    pub run: String,
    /// Plant cycles replayed.
    pub cycles: u64,
    /// Controller activations replayed.
    pub activations: u64,
    /// Cycles the controller's fail-safe held the passive current.
    pub failsafe_cycles: u64,
    /// Cycles the plant's own fail-safe held it.
    pub plant_failsafe_cycles: u64,
    /// Deadline misses, as the command slot judged them again.
    pub deadline_misses: u64,
    /// Those misses by cause, attributed again from the run's timing (null
    /// for a run folder without `plant.timing`).
    #[serde(default)]
    pub misses_by_cause: Option<crate::misses::MissCauses>,
    /// Ride figures.
    pub ride: Ride,
    /// The first place where the replay left the run's decisions, if it did.
    pub first_difference: Option<String>,
}

fn failed(why: String) -> RunError {
    RunError::Replay(why)
}

/// A replay: its figures, every cycle's state for plots, and the plant's
/// decisions it followed.
pub struct Replay {
    /// The figures.
    pub summary: ReplaySummary,
    /// Every cycle, as `skyloop simulate` keeps it.
    pub trace: Trace,
    /// The plant's decisions, one a cycle.
    pub decisions: Vec<PlantDecision>,
    /// Each miss with its cause, attributed again (realtime runs).
    pub misses: Option<crate::misses::Attribution>,
}

/// Replays the run in `dir`.
pub fn replay(dir: &Path) -> Result<Replay> {
    let schedule = Schedule::load(&dir.join(RESOLVED_FILE))?;
    let kind = schedule.controller;
    for file in ["plant.json", "controller.json"] {
        let notes = read_value(&dir.join(file))
            .map(|v| v["notes"].clone())
            .unwrap_or_default();
        if let Some(n) = notes
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|n| n.as_str())
            .find(|n| n.starts_with("decisions:"))
        {
            return Err(failed(format!("{}: {n}", dir.join(file).display())));
        }
    }
    let plant_log =
        decisions::read::<PlantDecision>(&dir.join(decisions::PLANT_FILE)).map_err(failed)?;
    let controller_log = match kind {
        ControllerKind::Passive | ControllerKind::External => Vec::new(),
        _ => decisions::read::<ControllerDecision>(&dir.join(decisions::CONTROLLER_FILE))
            .map_err(failed)?,
    };
    for file in ["plant.json", "controller.json"] {
        if let Some(v) = read_value(&dir.join(file)) {
            let overflow = &v["decisions"]["overflow"];
            if overflow.as_u64().unwrap_or(0) > 0 {
                return Err(failed(format!(
                    "{}: {overflow} decisions did not fit the decision file; the run cannot be replayed",
                    dir.join(file).display(),
                )));
            }
        }
    }
    // What a calibration tool changed while the run went, applied at the same activations.
    let controller_json = read_value(&dir.join("controller.json"));
    if controller_json
        .as_ref()
        .and_then(|v| v["calibrations_unkept"].as_u64())
        .unwrap_or(0)
        > 0
    {
        return Err(failed(format!(
            "{}: more calibrations than were kept; the run cannot be replayed",
            dir.join("controller.json").display()
        )));
    }
    let calibrations: Vec<crate::calibrate::ControllerChange> =
        match controller_json.as_ref().and_then(|v| v.get("calibrations")) {
            Some(c) => serde_json::from_value(c.clone()).map_err(|e| {
                failed(format!(
                    "{}: field 'calibrations': {e}",
                    dir.join("controller.json").display()
                ))
            })?,
            None => Vec::new(),
        };
    if let Some(why) = calibrations
        .iter()
        .find_map(|c| crate::calibrate::check_change(&schedule, c).err())
    {
        return Err(failed(format!(
            "{}: {why}",
            dir.join("controller.json").display()
        )));
    }
    let mut r = Replayer::new(&schedule, controller_log)?;
    r.calibrations = calibrations;
    if kind == ControllerKind::External {
        // The ECU cannot be replayed: the commands the plant took from it are.
        r.taken = Some(
            decisions::read::<TakenCommand>(&dir.join(decisions::TAKEN_FILE)).map_err(failed)?,
        );
    }
    for (k, d) in plant_log.iter().enumerate() {
        r.cycle(k as u64, d);
    }
    let (mut summary, trace) = r.finish(dir);
    let misses = if schedule.run.mode == skyloop_schedule::Mode::Realtime {
        let m = crate::misses::of_dir(dir, &schedule).map_err(failed)?;
        summary.misses_by_cause = Some(m.causes);
        Some(m)
    } else {
        None
    };
    Ok(Replay {
        misses,
        summary,
        trace,
        decisions: plant_log,
    })
}

/// The run's own figures, from `summary.json`, or `plant.json` for a node run on its own.
pub fn run_figures(dir: &Path) -> Result<(PathBuf, serde_json::Value)> {
    for file in ["summary.json", "plant.json"] {
        let path = dir.join(file);
        if let Some(v) = read_value(&path) {
            return Ok((path, v));
        }
    }
    Err(failed(format!(
        "{}: neither summary.json nor plant.json is there (or readable) to compare the replay with",
        dir.display()
    )))
}

/// A side file of the run as JSON, read bounded: a FIFO, a device or a
/// file past the supervisor's own limit is none.
fn read_value(path: &Path) -> Option<serde_json::Value> {
    let text = skyloop_core::params::read_bounded(
        path,
        crate::supervisor::MAX_RESULT_BYTES,
        "a run's result",
    )
    .ok()?;
    serde_json::from_str(&text).ok()
}

/// The differences between a replay and its run's figures: empty when equal bit for bit.
pub fn compare(replay: &ReplaySummary, run: &serde_json::Value) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(d) = &replay.first_difference {
        out.push(d.clone());
    }
    let ours = serde_json::to_value(replay).expect("a summary serialises");
    // The run's summary names the controller's fail-safe `failsafe_cycles`; plant.json `controller_failsafe_cycles`.
    let theirs_failsafe = if run.get("failsafe_cycles").is_some() {
        "failsafe_cycles"
    } else {
        "controller_failsafe_cycles"
    };
    let misses = if run.get("timing").is_some() {
        &run["timing"]["deadline_misses"]
    } else {
        &run["deadline_misses"]
    };
    let pairs = [
        ("cycles", &ours["cycles"], &run["cycles"]),
        (
            "failsafe_cycles",
            &ours["failsafe_cycles"],
            &run[theirs_failsafe],
        ),
        (
            "plant_failsafe_cycles",
            &ours["plant_failsafe_cycles"],
            &run["plant_failsafe_cycles"],
        ),
        ("deadline_misses", &ours["deadline_misses"], misses),
    ];
    for (name, a, b) in pairs {
        if a != b {
            out.push(format!("{name}: replay {a}, run {b}"));
        }
    }
    let run_causes = &run["timing"]["misses_by_cause"];
    if !ours["misses_by_cause"].is_null()
        && !run_causes.is_null()
        && &ours["misses_by_cause"] != run_causes
    {
        out.push(format!(
            "misses_by_cause: replay {}, run {run_causes}",
            ours["misses_by_cause"]
        ));
    }
    // serde_json writes the shortest text that reads back as the same f64: equal values, equal bits.
    if let (Some(a), Some(b)) = (ours["ride"].as_object(), run["ride"].as_object()) {
        for (key, va) in a {
            if b.get(key) != Some(va) {
                out.push(format!(
                    "ride.{key}: replay {va}, run {}",
                    b.get(key).unwrap_or(&serde_json::Value::Null)
                ));
            }
        }
    } else {
        out.push("ride: the run has no ride figures".into());
    }
    out
}

/// A command the replayed controller sent, as the plant would see it.
#[derive(Clone, Copy)]
struct Sent {
    task_cycle: u64,
    frame_cycle: u64,
    wire_counter: u8,
    /// On CAN, the command messages on the wire up to and including this
    /// one's copies: the plant received it as one numbered at most this.
    wire_last: u64,
    /// None: the wire refused it (a current outside the DBC's range), nothing went out.
    command: Option<CommandMsg>,
}

/// The bus between the replayed plant and controller, for `transport = "can"`:
/// the nodes' wire model ([`crate::can_wire`]), its messages handed straight
/// to the receiving codec, minus the socket and the wall clock.
struct Bus {
    wire: CanWire,
    asm: SensorAssembly,
    counters: LinkCounters,
}

impl Bus {
    /// Sends frame k over the bus: the frame the controller assembles from it, if it completes.
    fn carry(&mut self, k: u64, frame: &SensorFrame) -> Option<(u64, SensorFrame, u8)> {
        let messages = self
            .wire
            .sensor_messages(k, &frame.values, frame.valid, &mut self.counters);
        let mut whole = None;
        for (data, id, len) in messages.iter() {
            let r = Received {
                id,
                data: *data,
                len,
                fd: len > 8,
                kernel_rx_ns: None,
            };
            for _ in 0..messages.faulted.copies {
                if let Some(f) = self.wire.sensor.take(&r, &mut self.asm, &mut self.counters) {
                    whole = Some((f.cycle, sensor_frame(&f), f.counter));
                }
            }
        }
        whole
    }

    /// The currents of a command as they come off the wire, or None when the wire refuses them.
    fn command_of(
        &mut self,
        current_a: &[f64; 4],
        failsafe: u8,
        cycle: u64,
        counter: u8,
    ) -> Option<([f64; 4], u8)> {
        let mut out = [0u8; 64];
        let (id, len) = self.wire.command.encode(
            current_a,
            failsafe,
            cycle,
            counter,
            &mut self.counters,
            &mut out,
        )?;
        let r = Received {
            id,
            data: out,
            len,
            fd: len > 8,
            kernel_rx_ns: None,
        };
        let c = self
            .wire
            .command
            .take(&r, &mut Sequence::default(), &mut self.counters)?;
        Some((c.current_cmd_a, c.failsafe))
    }
}

/// The activation whose command the plant took over CAN, as message `index`
/// (0: not kept), with E2E `counter`, answering the frame the plant named
/// `frame_cycle`. The plant's number pins it: the first activation with that
/// counter whose messages reach the number (messages lost on the way only
/// lower it, and counters repeat only 16 messages apart). Its frame may differ
/// from the one the plant named: classic CAN's 4-bit answer names the newest
/// frame with those bits, and a controller lagging 16 frames answered an
/// older one; the replay then latches it as the plant did, naming that frame.
/// Without a number, or past what the replay sent, the newest activation with
/// the counter and the frame.
fn taken_over_can(
    sent: &VecDeque<Sent>,
    counter: u8,
    frame_cycle: u64,
    index: u32,
) -> Option<Sent> {
    let at_index = if index == 0 {
        None
    } else {
        sent.iter()
            .find(|s| s.wire_counter == counter && s.wire_last >= index as u64)
    };
    at_index
        .or_else(|| {
            sent.iter()
                .rev()
                .find(|s| s.wire_counter == counter && s.frame_cycle == frame_cycle)
        })
        .copied()
}

/// The replay while it runs.
struct Replayer<'a> {
    schedule: &'a Schedule,
    plant: PlantTask,
    controller: Option<ControllerTask>,
    slot: CommandSlot,
    applied: crate::closed_loop::Applied,
    bus: Option<Bus>,
    log: Vec<ControllerDecision>,
    next: usize,
    sent: VecDeque<Sent>,
    bad: u64,
    /// Whole frames the replayed bus has assembled (CAN).
    arrivals: u64,
    /// Command messages the replayed controller put on the bus (CAN).
    wire_messages: u64,
    misses: u64,
    plant_failsafe_cycles: u64,
    controller_failsafe_cycles: u64,
    cycles: u64,
    first_difference: Option<String>,
    /// Calibrations the run applied, by task cycle.
    calibrations: Vec<crate::calibrate::ControllerChange>,
    /// The schedule's `tunable.*` stimuli, computed again as the controller computed them.
    stimuli: crate::calibrate::stimulus::TunableStimuli,
    /// An ECU on the bus: the commands the run took up from it, in order.
    taken: Option<Vec<TakenCommand>>,
    taken_next: usize,
}

/// Commands kept for matching against the plant's take-ups: the plant takes up
/// none older than its answer window, so a few hundred is ample.
const SENT_KEPT: usize = 512;

impl<'a> Replayer<'a> {
    fn new(schedule: &'a Schedule, log: Vec<ControllerDecision>) -> Result<Self> {
        let kind = schedule.controller;
        let plant = PlantTask::new(schedule, kind, crate::closed_loop::Keep::Trace)?;
        let rt = &schedule.realtime;
        let slot = CommandSlot::new(
            rt.ratio(),
            rt.command_timeout_cycles as u64,
            schedule.controller_params.failsafe.recover_cycles as u64,
            plant.passive_current_a(),
        );
        let bus = match schedule.run.transport {
            Transport::Can if kind != ControllerKind::Passive => Some(Bus {
                wire: CanWire::new(schedule)?,
                asm: SensorAssembly::default(),
                counters: LinkCounters::default(),
            }),
            _ => None,
        };
        Ok(Replayer {
            schedule,
            applied: slot.passive(),
            plant,
            controller: ControllerTask::new(schedule, kind)?,
            slot,
            bus,
            log,
            next: 0,
            sent: VecDeque::with_capacity(SENT_KEPT),
            bad: 0,
            arrivals: 0,
            wire_messages: 0,
            misses: 0,
            plant_failsafe_cycles: 0,
            controller_failsafe_cycles: 0,
            cycles: 0,
            first_difference: None,
            calibrations: Vec::new(),
            stimuli: crate::calibrate::stimulus::TunableStimuli::new(schedule),
            taken: None,
            taken_next: 0,
        })
    }

    fn differs(&mut self, why: impl FnOnce() -> String) {
        if self.first_difference.is_none() {
            self.first_difference = Some(why());
        }
    }

    /// Plant cycle k, as decision `d` says the run went.
    fn cycle(&mut self, k: u64, d: &PlantDecision) {
        if (self.controller.is_some() || self.taken.is_some()) && k > 0 {
            if d.taken_tag != NONE {
                self.latch(k, d);
            }
            if d.has(PlantDecision::BAD_FRAMES) {
                self.bad += 1;
            }
            let a = self.slot.select(k, self.bad);
            for (name, flag, ours) in [
                (
                    "deadline miss",
                    PlantDecision::DEADLINE_MISS,
                    a.deadline_miss,
                ),
                (
                    "plant fail-safe",
                    PlantDecision::PLANT_FAILSAFE,
                    a.plant_failsafe,
                ),
            ] {
                if ours != d.has(flag) {
                    self.differs(|| {
                        format!("cycle {k}: {name}: replay {ours}, run {}", d.has(flag))
                    });
                }
            }
            self.misses += a.deadline_miss as u64;
            self.plant_failsafe_cycles += a.plant_failsafe as u64;
            self.controller_failsafe_cycles +=
                (a.command.is_some() && a.controller_failsafe != 0) as u64;
            self.applied = a;
        }
        let current_a = self.applied.current_a;
        if hash_f64(&current_a) != d.applied_hash {
            self.differs(|| {
                format!("cycle {k}: the currents applied ({current_a:?} A in the replay)")
            });
        }
        let frame = self.plant.step(current_a);
        self.cycles += 1;
        if self.plant.state_hash() != d.state_hash {
            self.differs(|| format!("cycle {k}: the plant's state after the step"));
        }
        if self.controller.is_some() {
            self.answer(k, &frame);
        }
    }

    /// Latches the command decision `d` says the plant took before step k.
    fn latch(&mut self, k: u64, d: &PlantDecision) {
        if let Some(taken) = &self.taken {
            let found = taken[self.taken_next.min(taken.len())..]
                .iter()
                .position(|t| t.tag == d.taken_tag);
            match found {
                Some(n) => {
                    let t = taken[self.taken_next + n];
                    self.taken_next += n + 1;
                    let (wire_counter, wire_index) = decisions::can_tag_parts(t.tag);
                    self.slot.latch(CommandMsg {
                        task_cycle: CommandMsg::NO_TASK_CYCLE,
                        wire_counter,
                        wire_index,
                        ..CommandMsg::new(t.answers, t.current_a, t.failsafe)
                    });
                }
                None => self.differs(|| {
                    format!("cycle {k}: the run took up a command (tag {:#x}) that its taken-command file does not hold", d.taken_tag)
                }),
            }
            return;
        }
        let found = if d.taken_tag & CAN_TAG != 0 {
            let (counter, index) = decisions::can_tag_parts(d.taken_tag);
            let low = if self.schedule.can.layout.is_fd() {
                d.taken_answers & 0xFFFF_FFFF
            } else {
                d.taken_answers & 0xFFFF
            };
            taken_over_can(&self.sent, counter, low, index)
        } else {
            self.sent
                .iter()
                .rev()
                .find(|s| s.task_cycle == d.taken_tag)
                .copied()
        };
        match found.and_then(|s| s.command) {
            Some(mut c) => {
                c.cycle = d.taken_answers;
                self.slot.latch(c);
            }
            None => {
                let sent = self.wire_messages;
                self.differs(|| format!("cycle {k}: the run took up a command (tag {:#x}, answering frame {}) that the replayed controller did not send ({sent} command messages sent by then)", d.taken_tag, d.taken_answers))
            }
        }
    }

    /// Runs the controller activations that processed frame k: on shared
    /// memory those that name its cycle, on CAN those that took the whole frame
    /// the bus assembled from it (a garbled one may name the last cycle).
    fn answer(&mut self, k: u64, frame: &SensorFrame) {
        let input_frame = match &mut self.bus {
            None => Some((k, *frame, k as u8)),
            Some(bus) => bus.carry(k, frame),
        };
        let Some((cycle, frame, alive_counter)) = input_frame else {
            return;
        };
        self.arrivals += 1;
        let can = self.bus.is_some();
        while let Some(d) = self.log.get(self.next).copied() {
            let this_frame = if can {
                d.arrival as u64 == self.arrivals
            } else {
                d.frame_cycle == cycle
            };
            if !this_frame {
                break;
            }
            self.next += 1;
            let input = controller_input(frame, alive_counter, d.fresh, d.link_ok);
            if input_hash(&input) != d.input_hash {
                self.differs(|| format!("controller task cycle {}: its input from frame {cycle} (the frame it received was not the one the plant sent: lost or mixed on the link?)", d.task_cycle));
            }
            let controller = self.controller.as_mut().expect("a controller");
            // The calibrations from outside, then the stimuli, as the controller applied them.
            let mut outside = crate::calibrate::stimulus::Outside {
                task: controller,
                stimuli: &mut self.stimuli,
            };
            crate::calibrate::apply_at(&mut outside, &self.calibrations, d.task_cycle);
            self.stimuli.apply(controller, cycle);
            let cmd = controller.process(&input);
            if hash_f64(&cmd.current_cmd_a) != d.command_hash {
                self.differs(|| {
                    format!(
                        "controller task cycle {}: the currents it commanded for frame {cycle}",
                        d.task_cycle
                    )
                });
            }
            // As the controller sent it (its frame named by the cycle the
            // frame carried), then as the wire gives it to the plant.
            let sent = CommandMsg {
                wire_counter: d.wire_counter,
                ..command_msg(&cmd, &SensorMsg::of(cycle, &frame), d.task_cycle)
            };
            let command = match &mut self.bus {
                None => Some(sent),
                Some(bus) => bus
                    .command_of(&sent.current_cmd_a, sent.failsafe, cycle, d.wire_counter)
                    .map(|(current_cmd_a, failsafe)| CommandMsg {
                        current_cmd_a,
                        failsafe,
                        ..sent
                    }),
            };
            if self.sent.len() == SENT_KEPT {
                self.sent.pop_front();
            }
            if let (Some(bus), Some(_)) = (&self.bus, command) {
                self.wire_messages += bus.wire.command_fault(cycle).copies as u64;
            }
            self.sent.push_back(Sent {
                task_cycle: d.task_cycle,
                frame_cycle: cycle,
                wire_counter: d.wire_counter,
                wire_last: self.wire_messages,
                command,
            });
        }
    }

    fn finish(self, dir: &Path) -> (ReplaySummary, Trace) {
        let mut first_difference = self.first_difference;
        if first_difference.is_none() && self.next < self.log.len() {
            let d = self.log[self.next];
            first_difference = Some(format!("controller task cycle {}: it processed frame {}, which the replay never delivered to it", d.task_cycle, d.frame_cycle));
        }
        let outcome = self.plant.finish();
        let summary = ReplaySummary {
            run: dir.display().to_string(),
            cycles: self.cycles,
            activations: self.next as u64,
            failsafe_cycles: self.controller_failsafe_cycles,
            plant_failsafe_cycles: self.plant_failsafe_cycles,
            deadline_misses: self.misses,
            misses_by_cause: None,
            ride: outcome.ride,
            first_difference,
        };
        (summary, outcome.trace.expect("the replay keeps a trace"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sent(task_cycle: u64, frame_cycle: u64, wire_counter: u8, wire_last: u64) -> Sent {
        Sent {
            task_cycle,
            frame_cycle,
            wire_counter,
            wire_last,
            command: None,
        }
    }

    #[test]
    fn a_command_over_can_is_the_first_activation_whose_messages_reach_the_plants_number() {
        // No new frame after 300: the controller answers it 17 times, with
        // counters 1..=15, 0, 1; the first and the last share counter 1.
        let log: VecDeque<Sent> = (0..17)
            .map(|i| sent(1000 + i, 300, ((i + 1) % 16) as u8, 41 + i))
            .collect();
        // The plant took the first (message 41), before the fail-safe's answers came.
        assert_eq!(
            taken_over_can(&log, 1, 300, 41).map(|s| s.task_cycle),
            Some(1000)
        );
        // Or the last (message 57).
        assert_eq!(
            taken_over_can(&log, 1, 300, 57).map(|s| s.task_cycle),
            Some(1016)
        );
        // Three messages lost before the first: it still is the first.
        assert_eq!(
            taken_over_can(&log, 1, 300, 38).map(|s| s.task_cycle),
            Some(1000)
        );
        // A recording without numbers takes the newest, as before; so does a
        // number beyond what the replay sent.
        assert_eq!(
            taken_over_can(&log, 1, 300, 0).map(|s| s.task_cycle),
            Some(1016)
        );
        assert_eq!(
            taken_over_can(&log, 1, 300, 90).map(|s| s.task_cycle),
            Some(1016)
        );
        // The plant named frame 316 (classic CAN's 4 bits of 300): its number
        // still pins the activation.
        assert_eq!(
            taken_over_can(&log, 1, 316, 41).map(|s| s.task_cycle),
            Some(1000)
        );
        // Nothing with that counter and frame, and no number: none.
        assert!(taken_over_can(&log, 1, 301, 0).is_none());
    }
}

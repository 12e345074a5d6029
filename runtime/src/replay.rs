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
//! On CAN the controller's input is rebuilt from the plant's frames through
//! the wire model, which holds while every sensor message reached the
//! controller. A controller whose socket lost messages (its receive queue
//! full while the process was stalled) assembled frames the model cannot
//! know. Frames lost whole only shift the count of frames the controller
//! assembled, which replay follows (each activation still takes the frame it
//! names). A frame assembled from the messages of two (the 4-bit alive
//! counter repeats 16 frames on) cannot be rebuilt: for such activations, on
//! classic CAN only, and only where the run shows the loss (the controller
//! had assembled fewer frames than the replayed bus, or its socket counted
//! drops since the last input replay rebuilt), replay takes the input the
//! controller recorded (`controller.inputs`,
//! [`InputRecord`]), checks it against the decision's input digest, and
//! computes the command from it, which must still equal the command the run
//! computed. The summary counts them (`recorded_inputs`). An input that
//! differs with no loss to explain it stays a difference.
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
    self, hash_f64, ControllerDecision, InputRecord, PlantDecision, TakenCommand, CAN_TAG, NONE,
};
use crate::error::{Result, RunError};
use crate::ride::Ride;
use skyloop_controller::failsafe::ControllerInput;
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
    /// Controller activations (CAN) that took the input the controller
    /// recorded, because the link lost messages before them: their commands
    /// are still checked, their inputs are not rebuilt from the plant's frames.
    #[serde(default)]
    pub recorded_inputs: u64,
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
    let inputs = match (&schedule.run.transport, controller_log.is_empty()) {
        (Transport::Can, false) => read_inputs(dir, &controller_log)?,
        _ => None,
    };
    let mut r = Replayer::new(&schedule, controller_log)?;
    r.inputs = inputs;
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

/// The controller's recorded inputs (`controller.inputs`), one per decision:
/// None for a run folder from before they were kept.
fn read_inputs(dir: &Path, log: &[ControllerDecision]) -> Result<Option<Vec<InputRecord>>> {
    let path = dir.join(decisions::INPUTS_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let inputs = decisions::read::<InputRecord>(&path).map_err(failed)?;
    // A controller killed between its decision and its input leaves one
    // decision without its input.
    if inputs.len() != log.len() && inputs.len() + 1 != log.len() {
        return Err(failed(format!(
            "{}: holds {} inputs for the {} activations of {}",
            path.display(),
            inputs.len(),
            log.len(),
            decisions::CONTROLLER_FILE
        )));
    }
    if let Some((i, d)) = inputs
        .iter()
        .zip(log)
        .find(|(i, d)| i.task_cycle != d.task_cycle)
    {
        return Err(failed(format!(
            "{}: an input of task cycle {} stands where {} has task cycle {}",
            path.display(),
            i.task_cycle,
            decisions::CONTROLLER_FILE,
            d.task_cycle
        )));
    }
    Ok(Some(inputs))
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
    /// The controller's recorded inputs, one per decision (CAN).
    inputs: Option<Vec<InputRecord>>,
    /// Whole frames the replayed bus assembled that the controller never did:
    /// lost on the link (CAN).
    frames_lost: i64,
    /// The socket's drop count at the last activation whose input the
    /// replayed bus rebuilt: a drop since then may have mixed a frame.
    last_good_dropped: u64,
    /// Activations that took their recorded input.
    recorded_inputs: u64,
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
            inputs: None,
            frames_lost: 0,
            last_good_dropped: 0,
            recorded_inputs: 0,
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
    /// the bus assembled from it (a garbled one may name the last cycle). On
    /// CAN the controller's count of frames assembled falls behind the bus's
    /// by each frame the link lost; an activation whose count is behind by more
    /// than before, at the frame it names, is the first after a loss.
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
            let input = if can {
                let behind = self.arrivals as i64 - (d.arrival as i64 + self.frames_lost);
                // A frame not carried yet; or the controller ahead, or at this
                // count with another frame: it lost frames, the bus will catch up.
                if d.frame_cycle > cycle || behind < 0 || (behind == 0 && d.frame_cycle != cycle) {
                    break;
                }
                self.frames_lost += behind;
                let ours = controller_input(frame, alive_counter, d.fresh, d.link_ok);
                self.input_of(&d, ours, d.frame_cycle == cycle, behind > 0)
            } else {
                if d.frame_cycle != cycle {
                    break;
                }
                let input = controller_input(frame, alive_counter, d.fresh, d.link_ok);
                if input_hash(&input) != d.input_hash {
                    self.differs(|| {
                        format!(
                            "controller task cycle {}: its input from frame {cycle}",
                            d.task_cycle
                        )
                    });
                }
                input
            };
            self.next += 1;
            let cycle = d.frame_cycle;
            let frame = input.frame;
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

    /// The input activation `d` took on CAN: `ours`, the one the bus rebuilt
    /// from the plant's frames, when it is of the frame the activation names
    /// (`same_frame`) and the one the run hashed; else, where the link lost
    /// messages before it, the one the controller recorded. The evidence
    /// comes from outside the controller's own decoding: it had assembled
    /// fewer frames than the bus by this frame (`frames_lost`), or its
    /// socket counted drops since the last input the bus rebuilt (a frame
    /// mixed from messages 16 frames apart is one turn of the 4-bit counters,
    /// which E2E cannot see; a made-do repeat of it comes later still). Only
    /// classic CAN can mix a frame: on CAN FD a frame is one message, lost
    /// whole or not at all, and the record is never taken.
    ///
    /// The record is checked against the hash its decision holds, not
    /// against the plant's frames: a controller that decoded wrongly just
    /// after a loss passes here, and is caught at the next rebuilt input.
    fn input_of(
        &mut self,
        d: &ControllerDecision,
        ours: ControllerInput,
        same_frame: bool,
        frames_lost: bool,
    ) -> ControllerInput {
        let rebuilt = same_frame.then_some(ours);
        // A controller killed between its decision and its input leaves the
        // last decision without one.
        let record = self.inputs.as_ref().and_then(|i| i.get(self.next)).copied();
        if let Some(i) = rebuilt.filter(|i| input_hash(i) == d.input_hash) {
            if let Some(r) = record {
                self.last_good_dropped = r.dropped;
            }
            return i;
        }
        let mixes = !self.schedule.can.layout.is_fd();
        let dropped = record.is_some_and(|r| r.dropped > self.last_good_dropped);
        let lost = mixes && (dropped || frames_lost);
        match record {
            Some(r) if lost => {
                if input_hash(&r.input) != d.input_hash {
                    self.differs(|| format!("controller task cycle {}: {} holds another input than the one its decision hashed", d.task_cycle, decisions::INPUTS_FILE));
                }
                self.recorded_inputs += 1;
                r.input
            }
            _ => {
                let why = match (record.is_some(), lost) {
                    (true, _) => "the frame it received was not the one the plant sent, and the link lost no message before it",
                    (false, true) => "the link lost messages before it, and the run kept no controller.inputs to take it from",
                    (false, false) => "the frame it received was not the one the plant sent: lost or mixed on the link?",
                };
                self.differs(|| {
                    format!(
                        "controller task cycle {}: its input from frame {} ({why})",
                        d.task_cycle, d.frame_cycle
                    )
                });
                ours
            }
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
            recorded_inputs: self.recorded_inputs,
            first_difference,
        };
        (summary, outcome.trace.expect("the replay keeps a trace"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::Keep;
    use skyloop_io::can::protocol::SensorFromBus;

    /// The decisions and inputs of a run over CAN whose controller received
    /// every sensor message but the ones numbered `lost` (1 the first), its
    /// socket counting them as dropped: the nodes' steps in one loop, the
    /// plant taking up no command (the slot's fail-safe then acts, as replay
    /// judges it too), the link the wire model with those messages taken out,
    /// as a full socket queue would.
    fn run_over_can(
        schedule: &Schedule,
        lost: std::ops::RangeInclusive<u64>,
    ) -> (
        Vec<PlantDecision>,
        Vec<ControllerDecision>,
        Vec<InputRecord>,
    ) {
        let kind = schedule.controller;
        let mut plant = PlantTask::new(schedule, kind, Keep::Trace).unwrap();
        let mut controller = ControllerTask::new(schedule, kind).unwrap().unwrap();
        let rt = &schedule.realtime;
        let mut slot = CommandSlot::new(
            rt.ratio(),
            rt.command_timeout_cycles as u64,
            schedule.controller_params.failsafe.recover_cycles as u64,
            plant.passive_current_a(),
        );
        let wire = CanWire::new(schedule).unwrap();
        let (mut sent, mut asm, mut received) = (
            LinkCounters::default(),
            SensorAssembly::default(),
            LinkCounters::default(),
        );
        let (mut plant_log, mut log, mut inputs) = (Vec::new(), Vec::new(), Vec::new());
        let (mut applied, mut messages, mut arrivals) = (slot.passive(), 0u64, 0u32);
        let mut last_cycle = None;
        for k in 0..schedule.cycles() {
            let mut flags = 0;
            if k > 0 {
                applied = slot.select(k, 0);
                flags |= (PlantDecision::DEADLINE_MISS * applied.deadline_miss as u32)
                    | (PlantDecision::PLANT_FAILSAFE * applied.plant_failsafe as u32);
            }
            let frame = plant.step(applied.current_a);
            plant_log.push(PlantDecision {
                applied_hash: hash_f64(&applied.current_a),
                state_hash: plant.state_hash(),
                flags,
                ..PlantDecision::empty()
            });
            let on_wire = wire.sensor_messages(k, &frame.values, frame.valid, &mut sent);
            let mut newest = None;
            for (data, id, len) in on_wire.iter() {
                for _ in 0..on_wire.faulted.copies {
                    messages += 1;
                    if lost.contains(&messages) {
                        continue;
                    }
                    let r = Received {
                        id,
                        data: *data,
                        len,
                        fd: len > 8,
                        kernel_rx_ns: None,
                    };
                    if let Some(f) = wire.sensor.take(&r, &mut asm, &mut received) {
                        arrivals += 1;
                        let ok = f.link_ok && newest.is_none_or(|n: SensorFromBus| n.link_ok);
                        newest = Some(SensorFromBus { link_ok: ok, ..f });
                    }
                }
            }
            let Some(f) = newest else { continue };
            let task_cycle = log.len() as u64;
            let fresh = Some(f.cycle) != last_cycle;
            last_cycle = Some(f.cycle);
            let input = controller_input(sensor_frame(&f), f.counter, fresh, f.link_ok);
            let cmd = controller.process(&input);
            log.push(ControllerDecision {
                task_cycle,
                frame_cycle: f.cycle,
                input_hash: input_hash(&input),
                command_hash: hash_f64(&cmd.current_cmd_a),
                arrival: arrivals,
                fresh,
                link_ok: f.link_ok,
                wire_counter: ((task_cycle + 1) % 16) as u8,
                ..Default::default()
            });
            // The socket's drop count, as the kernel gives it with each frame.
            let dropped = lost.clone().filter(|m| *m <= messages).count() as u64;
            inputs.push(InputRecord {
                task_cycle,
                input,
                dropped,
            });
        }
        (plant_log, log, inputs)
    }

    fn replayed(
        schedule: &Schedule,
        plant_log: &[PlantDecision],
        log: Vec<ControllerDecision>,
        inputs: Option<Vec<InputRecord>>,
    ) -> ReplaySummary {
        let mut r = Replayer::new(schedule, log).unwrap();
        r.inputs = inputs;
        for (k, d) in plant_log.iter().enumerate() {
            r.cycle(k as u64, d);
        }
        r.finish(Path::new("run")).0
    }

    fn can_schedule() -> Schedule {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/ride_grade_b_80kmh.toml");
        let mut s = Schedule::resolve(&path, &["duration_s=0.4".parse().unwrap()], None)
            .unwrap()
            .schedule;
        s.run.transport = Transport::Can;
        s
    }

    /// Sensor messages a frame takes on the schedule's bus.
    fn per_frame(schedule: &Schedule) -> u64 {
        let m = CanWire::new(schedule).unwrap().sensor_messages(
            0,
            &[0.0; skyloop_core::channel::CHANNELS],
            0,
            &mut LinkCounters::default(),
        );
        m.iter().count() as u64
    }

    #[test]
    fn frames_the_link_lost_whole_shift_the_controllers_count_and_replay_follows() {
        let schedule = can_schedule();
        let p = per_frame(&schedule);
        // Frames 101 to 103, every message.
        let (plant_log, log, inputs) = run_over_can(&schedule, 101 * p + 1..=104 * p);
        assert_eq!(log.len() as u64, schedule.cycles() - 3);
        let after = log.iter().position(|d| d.frame_cycle == 104).unwrap();
        assert!(!log[after].link_ok, "the gap fails the E2E check");
        assert_eq!(log[after].arrival, 102, "the controller's 102nd frame");
        for kept in [Some(inputs), None] {
            let s = replayed(&schedule, &plant_log, log.clone(), kept);
            assert_eq!((s.first_difference, s.recorded_inputs), (None, 0));
            assert_eq!(s.activations, log.len() as u64);
        }
    }

    #[test]
    fn a_frame_mixed_from_two_is_taken_as_recorded_and_its_command_still_checked() {
        let schedule = can_schedule();
        let p = per_frame(&schedule);
        assert!(p >= 2, "classic CAN carries a frame in several messages");
        // Frame 100's last message to frame 116's last but one: frame 116's
        // last message completes what frame 100 began (one alive counter).
        let (plant_log, log, inputs) = run_over_can(&schedule, 101 * p..=117 * p - 1);
        let n = log.len() as u64;
        assert_eq!(
            n,
            schedule.cycles() - 16,
            "17 frames lost, one assembled of two"
        );
        // Its E2E check passes: 16 frames lost are one turn of the 4-bit
        // counters; the socket's drop count tells.
        let mixed = inputs.iter().position(|i| i.dropped > 0).unwrap();
        assert!(log[mixed].link_ok);
        let frame = log[mixed].frame_cycle;
        assert!(frame == 100 || frame == 116, "{frame}");
        let task = log[mixed].task_cycle;

        // The lossless run replays with no recorded input taken.
        // (Messages count from 1: none is lost.)
        let (p0, l0, i0) = run_over_can(&schedule, 0..=0);
        let s0 = replayed(&schedule, &p0, l0, Some(i0));
        assert_eq!((s0.first_difference, s0.recorded_inputs), (None, 0));

        // With the inputs: the mixed frame's activation takes its recorded
        // input; every command equals the run's.
        let s = replayed(&schedule, &plant_log, log.clone(), Some(inputs.clone()));
        assert_eq!(s.first_difference, None);
        assert_eq!((s.recorded_inputs, s.activations), (1, n));

        // Without them, as from a run folder before they were kept: there it leaves the run.
        let s = replayed(&schedule, &plant_log, log.clone(), None);
        let d = s.first_difference.unwrap();
        assert!(
            d.starts_with(&format!(
                "controller task cycle {task}: its input from frame {frame}"
            )) && d.contains("kept no controller.inputs"),
            "{d}"
        );

        // A controller that computed another command from the recorded input is caught.
        let mut tampered = log.clone();
        tampered[mixed].command_hash ^= 1;
        let s = replayed(&schedule, &plant_log, tampered, Some(inputs.clone()));
        assert_eq!(
            s.first_difference.unwrap(),
            format!("controller task cycle {task}: the currents it commanded for frame {frame}")
        );

        // And so is a recorded input that is not the one its decision hashed.
        let mut forged = inputs.clone();
        forged[mixed].input.frame.values[0] += 1.0;
        let s = replayed(&schedule, &plant_log, log.clone(), Some(forged));
        assert!(s.first_difference.unwrap().contains("holds another input"));

        // Where the link lost nothing, an input other than the plant's frame
        // gives stays a difference, recorded or not.
        let (mut other, mut other_inputs, at) = (log, inputs, 40);
        other_inputs[at].input.frame.values[0] += 1.0;
        other[at].input_hash = input_hash(&other_inputs[at].input);
        let s = replayed(&schedule, &plant_log, other, Some(other_inputs));
        let d = s.first_difference.unwrap();
        assert!(
            d.starts_with("controller task cycle 40: its input from frame 40")
                && d.contains("the link lost no message before it"),
            "{d}"
        );
    }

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

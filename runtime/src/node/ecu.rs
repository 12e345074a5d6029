//! The plant's end of a device under test's own bus (`law = "external"`):
//! the residual bus of [`BenchBus`] on a SocketCAN interface, each message on
//! its own period, and the ECU's command taken up as any controller's.
//!
//! The ECU's control period is its command message's: the plant keeps
//! stepping at 1 kHz and holds the last command between commands. A command
//! answers the last frame of the message it answers (`[can] answers`), or for
//! a time-triggered ECU the plant's last frame. In lockstep the plant waits,
//! after each answered message, for the next command message, whatever it
//! says: the E2E checks and the slot judge it.

use std::sync::Arc;

use skyloop_io::can::bench::{BenchBus, FromEcu, MessageCounts, PlantValues};
use skyloop_io::can::e2e::LinkCounters;
use skyloop_io::can::plan::{needs_plant_state, Sender};
use skyloop_io::can::socket::CanPort;
use skyloop_io::messages::{CommandMsg, SensorMsg};
use skyloop_io::record::FrameTap;
use skyloop_schedule::limits::PLANT_STEP_S;
use skyloop_schedule::{Mode, Schedule};

use super::bus::send_faulted;
use crate::alloc_count::in_transport;
use crate::calibrate::residual::{ResidualChange, ResidualChanges, Residuals};
use crate::can_wire::{due, frame_fault, Faulted};
use crate::closed_loop::link::PlantLink;
use crate::error::{Result, RunError};
use crate::rt::now_ns;
use skyloop_schedule::can::Message;
use skyloop_schedule::can::SignalSet;
use skyloop_schedule::{CanFault, CanFaultKind};

/// The plant's end of the ECU's bus.
pub struct EcuBus {
    port: CanPort,
    bench: BenchBus,
    out: [u8; 64],
    lockstep: bool,
    /// The cycle and send time of the last frame the command answers.
    trigger: Option<(u64, u64)>,
    /// Command messages received so far, refused ones included.
    commands_in: u64,
    /// `commands_in` when the answered message last went out.
    commands_at_trigger: u64,
    /// An answer is due to the answered message last sent.
    awaiting: bool,
    bad: u64,
    send_errors: u64,
    /// The cycle each ECU message last came in good, for its timeout.
    last_good: Vec<Option<u64>>,
    late: Vec<bool>,
    timeout_cycles: Vec<u64>,
    cycle: u64,
    faults: Vec<CanFault>,
    sets: Vec<SignalSet>,
    /// Each set signal's own value, restored after its window.
    set_base: Vec<f64>,
    /// Where every frame sent and received goes for `/can/frames`, when recorded.
    frames: Option<FrameTap>,
    /// Whether a message carries plant signals beyond the sensor channels.
    wants_signals: bool,
    /// Every plant signal after the cycle's step, where `wants_signals`.
    signals: [f64; skyloop_fmu::SIGNAL_COUNT],
    /// The residual signals as XCP sets them, with a slave.
    xcp: Option<Arc<Residuals>>,
    /// The residual signals, (message, signal), in the table's order.
    residual_keys: Vec<(usize, usize)>,
    /// Each residual signal's value in the last XCP set applied.
    xcp_values: Vec<f64>,
    /// The number of the last XCP set applied.
    xcp_seq: u32,
    /// Each residual change XCP made, as applied; the first [`KEPT`].
    changes: Vec<Kept>,
    /// Changes applied beyond those kept, and changes the signal refused.
    changes_overflow: u64,
    changes_refused: u64,
}

/// Residual changes a run keeps, as the controller keeps its calibrations.
const KEPT: usize = 4096;

#[derive(Debug, Clone, Copy)]
struct Kept {
    seq: u32,
    cycle: u64,
    residual: usize,
    old: f64,
    new: f64,
}

impl EcuBus {
    /// Opens `iface` for the schedule's bus plan and prints the plan's load.
    pub fn open(iface: &str, schedule: &Schedule) -> Result<Self> {
        let plan = schedule
            .can
            .bus
            .clone()
            .ok_or_else(|| RunError::Unsupported {
                path: schedule.path.clone(),
                why: "law = \"external\" needs the ECU's DBC: [can] dbc = \"PATH\"",
            })?;
        let port = CanPort::open(iface)?;
        let loads = plan.loads(schedule.can.bitrate, schedule.can.data_bitrate);
        eprintln!(
            "can: {iface}, the bus of {} (ECU {}), {} messages: bus load {:.1} %",
            plan.dbc.display(),
            plan.ecu,
            plan.messages.len(),
            loads.iter().sum::<f64>() * 100.0
        );
        for w in &plan.warnings {
            eprintln!("can: warning: {w}");
        }
        let step_ns = (PLANT_STEP_S * 1e9).round() as u64;
        let n = plan.messages.len();
        let timeout_cycles = plan
            .messages
            .iter()
            .map(|m| ((m.period_ns as f64 * plan.timeout_periods) / step_ns as f64).ceil() as u64)
            .collect();
        let bench = BenchBus::new(plan, step_ns);
        Ok(EcuBus {
            port,
            out: [0; 64],
            lockstep: schedule.run.mode == Mode::Lockstep,
            trigger: None,
            commands_in: 0,
            commands_at_trigger: 0,
            awaiting: false,
            bad: 0,
            send_errors: 0,
            last_good: vec![None; n],
            late: vec![false; n],
            timeout_cycles,
            cycle: 0,
            faults: schedule.can.faults.clone(),
            set_base: schedule
                .can
                .sets
                .iter()
                .map(|e| bench.residual(e.message, e.signal))
                .collect(),
            sets: schedule.can.sets.clone(),
            wants_signals: needs_plant_state(bench.plan()),
            signals: [0.0; skyloop_fmu::SIGNAL_COUNT],
            xcp: None,
            residual_keys: bench.plan().residuals(),
            xcp_values: Vec::new(),
            xcp_seq: 0,
            changes: Vec::new(),
            changes_overflow: 0,
            changes_refused: 0,
            bench,
            frames: None,
        })
    }

    /// Hands every frame this end sends and receives to `tap` from now on, for
    /// the recording's `/can/frames`: without allocating, a full tap counting a drop.
    pub fn record_frames(&mut self, tap: FrameTap) {
        self.frames = Some(tap);
    }

    /// The table an XCP slave sets the residual signals in, from now on read
    /// once a cycle.
    pub fn tune_over_xcp(&mut self) -> Arc<Residuals> {
        let r = Arc::new(Residuals::of(self.bench.plan()));
        self.xcp_values = (0..r.len()).map(|k| r.value(k)).collect();
        self.changes = Vec::with_capacity(KEPT);
        self.xcp = Some(r.clone());
        r
    }

    /// What XCP did to the residual bus.
    pub fn residual_changes(&self) -> ResidualChanges {
        let plan = self.bench.plan();
        ResidualChanges {
            applied: self
                .changes
                .iter()
                .map(|c| {
                    let (i, k) = self.residual_keys[c.residual];
                    let m = &plan.messages[i];
                    ResidualChange {
                        seq: c.seq,
                        cycle: c.cycle,
                        signal: format!("{}.{}", m.codec.name, m.codec.signals[k].name),
                        old: c.old,
                        new: c.new,
                    }
                })
                .collect(),
            overflow: self.changes_overflow,
            refused: self.changes_refused,
        }
    }

    /// Applies the newest XCP set, if a new one came: each value that changed
    /// becomes its signal's own, also under a `[[can.set]]` after its window.
    /// One atomic load a cycle; no allocation.
    #[inline]
    fn apply_xcp(&mut self, cycle: u64) {
        let Some(r) = &self.xcp else { return };
        let seq = r.seq();
        if seq == self.xcp_seq {
            return;
        }
        for k in 0..self.xcp_values.len().min(r.len()) {
            let new = r.value(k);
            let old = self.xcp_values[k];
            if new.to_bits() == old.to_bits() {
                continue;
            }
            self.xcp_values[k] = new;
            let (i, s) = self.residual_keys[k];
            if self.bench.set(i, s, new).is_err() {
                self.changes_refused += 1;
                continue;
            }
            for (e, base) in self.sets.iter().zip(&mut self.set_base) {
                if (e.message, e.signal) == (i, s) {
                    *base = new;
                }
            }
            if self.changes.len() < KEPT {
                self.changes.push(Kept {
                    seq,
                    cycle,
                    residual: k,
                    old,
                    new,
                });
            } else {
                self.changes_overflow += 1;
            }
        }
        self.xcp_seq = seq;
    }

    /// What each message of the plan did, by name.
    pub fn message_counts(&self) -> Vec<(String, MessageCounts)> {
        self.bench
            .plan()
            .messages
            .iter()
            .zip(&self.bench.counts)
            .map(|(m, c)| (m.codec.name.clone(), *c))
            .collect()
    }

    /// The counters of the whole bus, in the terms of skyloop's own link.
    pub fn counters(&self) -> LinkCounters {
        let mut l = LinkCounters::default();
        for c in &self.bench.counts {
            l.corrupt += c.corrupt;
            l.repeated += c.repeated;
            l.lost += c.lost;
            l.timeouts += c.timeouts;
            l.refused += c.refused + c.out_of_range;
            l.ok += c.received - c.corrupt - c.repeated;
        }
        l.send_errors = self.send_errors;
        l
    }

    /// Each ECU message missing past its timeout is counted once each time it
    /// stops coming. A wall-clock notion: in lockstep nothing is late.
    #[inline]
    fn judge_timeouts(&mut self) {
        if self.lockstep {
            return;
        }
        for i in 0..self.last_good.len() {
            if self.bench.plan().messages[i].sender != Sender::Ecu {
                continue;
            }
            let since = self.cycle - self.last_good[i].unwrap_or(0);
            let late = since > self.timeout_cycles[i];
            if late && !self.late[i] {
                self.bench.counts[i].timeouts += 1;
            }
            self.late[i] = late;
        }
    }
}

impl PlantLink for EcuBus {
    #[inline]
    fn send_sensor(&mut self, cycle: u64, msg: &SensorMsg) {
        self.cycle = cycle;
        self.apply_xcp(cycle);
        // `[[can.set]]`: a residual signal's value over its window, its own after.
        for (e, &base) in self.sets.iter().zip(&self.set_base) {
            let v = if (e.from_cycle..=e.to_cycle).contains(&cycle) {
                e.value
            } else {
                base
            };
            let _ = self.bench.set(e.message, e.signal, v);
        }
        for n in 0..self.bench.order().len() {
            let i = self.bench.order()[n];
            let fault = CanFault::entry_at(&self.faults, Message::Bus(i), cycle);
            if !due(cycle, self.bench.is_due(i, cycle), fault) {
                continue;
            }
            let kind = fault.map(|f| f.kind);
            let plant = PlantValues {
                sensors: &msg.values,
                valid: msg.valid,
                signals: &self.signals,
            };
            let Some((id, len)) = self
                .bench
                .encode(i, plant, frame_fault(kind), &mut self.out)
            else {
                continue;
            };
            let faulted = Faulted::of(kind);
            faulted.apply(&mut self.out[..len]);
            let tap = self.frames.as_ref().map(|t| (t, cycle));
            let sent = in_transport(|| {
                send_faulted(
                    &self.port,
                    id,
                    &self.out[..len],
                    len > 8,
                    faulted,
                    &mut self.send_errors,
                    tap,
                )
            });
            self.bench.sent(i, sent as u64);
            if self.bench.is_answered(i) && sent > 0 {
                self.trigger = Some((cycle, now_ns()));
                // An ECU drops a frame that fails its E2E check, and answers
                // nothing: lockstep waits only for the answer to a good one.
                if !matches!(
                    kind,
                    Some(
                        CanFaultKind::Corrupt
                            | CanFaultKind::WrongCrc
                            | CanFaultKind::CounterRepeat
                    )
                ) {
                    self.commands_at_trigger = self.commands_in;
                    self.awaiting = true;
                }
            }
        }
        if self.bench.plan().answers.is_none() {
            self.trigger = Some((cycle, now_ns()));
        }
        self.judge_timeouts();
    }

    #[inline]
    fn poll_command(&mut self) -> Option<CommandMsg> {
        let mut newest = None;
        while let Some(r) = in_transport(|| self.port.recv()) {
            // Every frame on the bus, also those the plan does not decode.
            if let Some(t) = &self.frames {
                t.push_received(self.cycle, &r);
            }
            match self.bench.take(&r) {
                Some(FromEcu::Command {
                    current_a,
                    failsafe,
                    ok,
                    counter,
                }) => {
                    self.commands_in += 1;
                    let c = self.bench.plan().command;
                    if !ok {
                        self.bad += 1;
                        continue;
                    }
                    self.last_good[c] = Some(self.cycle);
                    let Some((cycle, sent_ns)) = self.trigger else {
                        // Before the bench sent anything it can answer: not taken up.
                        continue;
                    };
                    newest = Some(CommandMsg {
                        sensor_published_ns: sent_ns,
                        task_cycle: CommandMsg::NO_TASK_CYCLE,
                        wire_counter: counter,
                        wire_index: self.commands_in as u32,
                        ..CommandMsg::new(cycle, current_a, failsafe)
                    });
                }
                Some(FromEcu::Other { message, ok: true }) => {
                    self.last_good[message] = Some(self.cycle);
                }
                Some(FromEcu::Other { ok: false, .. }) | None => {}
            }
        }
        newest
    }

    #[inline]
    fn bad_frames(&self) -> u64 {
        self.bad
    }

    #[inline]
    fn wants_signals(&self) -> bool {
        self.wants_signals
    }

    #[inline]
    fn residual_seq(&self) -> u32 {
        self.xcp_seq
    }

    #[inline]
    fn take_signals(&mut self, signals: &[f64; skyloop_fmu::SIGNAL_COUNT]) {
        self.signals = *signals;
    }

    #[inline]
    fn lockstep_done(&mut self, answered: bool) -> bool {
        match self.bench.plan().answers {
            Some(_) => {
                if self.awaiting && self.commands_in > self.commands_at_trigger {
                    self.awaiting = false;
                }
                !self.awaiting
            }
            None => answered,
        }
    }
}

//! The CAN side of the nodes (`--transport can`): sensor frames and damper
//! commands as DBC-defined frames on a SocketCAN interface, with E2E checks on
//! receive and the schedule's bus faults applied on send. Run control and
//! heartbeats stay on shared memory.

use crate::can_wire::{load_of, CanWire, Faulted};
use crate::error::Result;
use skyloop_io::can::e2e::{LinkCounters, Sequence};
use skyloop_io::can::protocol::{
    answered_cycle, AnswerGuard, SensorAssembly, SensorFromBus, ANSWER_WINDOW,
};
use skyloop_io::can::socket::{realtime_ns, CanPort};
use skyloop_io::messages::{CommandMsg, SensorMsg};
use skyloop_io::record::FrameTap;

use crate::rt::{now_ns, spin_until};
use skyloop_schedule::Schedule;

/// Above this share of the bus's capacity, frames queue: a warning at set-up.
const BUS_LOAD_WARN: f64 = 0.7;

/// Sends one message as its fault says, the fault already applied to its
/// payload; returns the copies that went out. Each copy that went out is
/// handed to `tap`, where there is one, as sent in its cycle.
pub(super) fn send_faulted(
    port: &CanPort,
    id: u16,
    data: &[u8],
    fd: bool,
    faulted: Faulted,
    send_errors: &mut u64,
    tap: Option<(&FrameTap, u64)>,
) -> u32 {
    if faulted.delay_ns > 0 {
        spin_until(now_ns() + faulted.delay_ns);
    }
    let mut sent = 0;
    for _ in 0..faulted.copies {
        if port.send(id, data, fd).is_err() {
            *send_errors += 1;
        } else {
            sent += 1;
            if let Some((t, cycle)) = tap {
                t.push_sent(cycle, id, data, fd);
            }
        }
    }
    sent
}

/// Kernel receive time as `CLOCK_MONOTONIC` ns (the kernel stamps on the realtime clock).
fn kernel_rx_monotonic(kernel_rx_ns: Option<u64>) -> u64 {
    let now_mono = now_ns();
    match kernel_rx_ns {
        Some(rx) => {
            let offset = realtime_ns() as i64 - now_mono as i64;
            (rx as i64 - offset).max(0) as u64
        }
        None => now_mono,
    }
}

/// The plant's end of the CAN link.
pub struct PlantCan {
    port: CanPort,
    wire: CanWire,
    seq: Sequence,
    /// What was received and refused.
    pub counters: LinkCounters,
    sent_ns: [u64; ANSWER_WINDOW as usize],
    last_sent: Option<u64>,
    stale_after_ns: u64,
    guard: AnswerGuard,
    frames_in: u64,
    delivered: u64,
    /// Where every frame sent and received goes for `/can/frames`, when recorded.
    frames: Option<FrameTap>,
}

/// What the plant got from the bus.
pub enum FromBus {
    /// A command that passed its checks.
    Command(CommandMsg),
    /// A frame that failed them (corrupt, repeated, lost, stale).
    Bad,
}

impl PlantCan {
    /// Opens `iface` for the plant and prints the bus load.
    pub fn open(iface: &str, schedule: &Schedule) -> Result<Self> {
        let port = CanPort::open(iface)?;
        let wire = CanWire::new(schedule)?;
        announce_load(schedule, iface)?;
        warn_small_queue(&port, "plant");
        Ok(PlantCan {
            port,
            wire,
            seq: Sequence::default(),
            counters: LinkCounters::default(),
            sent_ns: [0; ANSWER_WINDOW as usize],
            last_sent: None,
            // Staleness is a wall-clock notion: in lockstep a command is judged by
            // its counters and the cycle it answers alone.
            stale_after_ns: if schedule.run.mode == skyloop_schedule::Mode::Lockstep {
                u64::MAX
            } else {
                schedule.can.stale_after_ns
            },
            guard: AnswerGuard::new(schedule.can.layout.answer_bits()),
            frames_in: 0,
            delivered: 0,
            frames: None,
        })
    }

    /// Hands every frame this end sends and receives to `tap` from now on, for
    /// the recording's `/can/frames`: without allocating, a full tap counting a drop.
    pub fn record_frames(&mut self, tap: FrameTap) {
        self.frames = Some(tap);
    }

    /// Sends sensor frame `cycle`.
    #[inline]
    pub fn send_sensor(&mut self, cycle: u64, m: &SensorMsg) {
        let fd = self.wire.sensor.layout().is_fd();
        let messages = self
            .wire
            .sensor_messages(cycle, &m.values, m.valid, &mut self.counters);
        self.sent_ns[(cycle % ANSWER_WINDOW) as usize] = now_ns();
        self.last_sent = Some(cycle);
        let mut whole = !messages.is_empty();
        let tap = self.frames.as_ref().map(|t| (t, cycle));
        for (data, id, len) in messages.iter() {
            whole &= send_faulted(
                &self.port,
                id,
                &data[..len],
                fd,
                messages.faulted,
                &mut self.counters.send_errors,
                tap,
            ) > 0;
        }
        self.delivered += whole as u64;
    }

    /// Frames sent whole: each is one frame the controller assembles.
    #[inline]
    pub fn delivered(&self) -> u64 {
        self.delivered
    }

    /// Command frames so far that failed a check (see `LinkCounters::refused_frames`).
    #[inline]
    pub fn bad_frames(&self) -> u64 {
        self.counters.refused_frames()
    }

    /// Command messages received so far, refused ones included.
    #[inline]
    pub fn frames_in(&self) -> u64 {
        self.frames_in
    }

    /// The next command on the bus, if any.
    #[inline]
    pub fn poll(&mut self) -> Option<FromBus> {
        loop {
            let r = self.port.recv();
            self.counters.dropped = self.port.dropped();
            let r = r?;
            // Every frame on the bus, also those that are not the command.
            if let Some(t) = &self.frames {
                t.push_received(self.last_sent.unwrap_or(0), &r);
            }
            let Some(c) = self
                .wire
                .command
                .take(&r, &mut self.seq, &mut self.counters)
            else {
                continue;
            };
            self.frames_in += 1;
            let named = if c.link_ok {
                answered_cycle(
                    self.last_sent,
                    c.answers,
                    self.wire.sensor.layout().answer_bits(),
                )
            } else {
                None
            };
            // Staleness is judged in real time only (see `open`).
            let in_doubt = self.stale_after_ns != u64::MAX
                && self.guard.in_doubt(self.last_sent.unwrap_or(0), named);
            if !c.link_ok {
                return Some(FromBus::Bad);
            }
            let Some(cycle) = named else {
                // It answers no frame this plant sent: never take it up.
                self.counters.unmatched += 1;
                return Some(FromBus::Bad);
            };
            let sent = self.sent_ns[(cycle % ANSWER_WINDOW) as usize];
            let rx = kernel_rx_monotonic(c.kernel_rx_ns);
            // A frame in doubt may be far older than the one its bits name.
            if in_doubt || rx.saturating_sub(sent) > self.stale_after_ns {
                self.counters.stale += 1;
                return Some(FromBus::Bad);
            }
            self.guard.taken(cycle);
            // CAN carries neither the task cycle nor the controller's timing.
            return Some(FromBus::Command(CommandMsg {
                sensor_published_ns: sent,
                task_cycle: CommandMsg::NO_TASK_CYCLE,
                wire_counter: c.counter,
                wire_index: self.frames_in as u32,
                ..CommandMsg::new(cycle, c.current_cmd_a, c.failsafe)
            }));
        }
    }
}

/// Says so when the kernel granted a receive queue smaller than asked: a
/// stalled node then loses frames sooner (replay still follows them).
fn warn_small_queue(port: &CanPort, role: &str) {
    use skyloop_io::can::socket::RCVBUF_BYTES;
    // The kernel reports twice what it grants, half of it its bookkeeping.
    let granted = port.rcvbuf_bytes() / 2;
    if granted < RCVBUF_BYTES as usize {
        eprintln!(
            "can: {}: the {role}'s receive queue is {} kB, not the {} kB asked (net.core.rmem_max caps it without CAP_NET_ADMIN; sysctl -w net.core.rmem_max={RCVBUF_BYTES} raises it)",
            port.iface(),
            granted / 1024,
            RCVBUF_BYTES / 1024
        );
    }
}

fn announce_load(schedule: &Schedule, iface: &str) -> Result<()> {
    let load = load_of(schedule)?;
    let fd = schedule.can.layout.is_fd();
    let rates = if fd {
        format!(
            "{:.0} kbit/s nominal, {:.0} kbit/s data",
            schedule.can.bitrate / 1e3,
            schedule.can.data_bitrate / 1e3
        )
    } else {
        format!("{:.0} kbit/s", schedule.can.bitrate / 1e3)
    };
    eprintln!(
        "can: {iface}, {} frames, {rates}: bus load {:.1} %",
        if fd { "CAN FD" } else { "classic CAN" },
        load * 100.0
    );
    if load > BUS_LOAD_WARN {
        eprintln!(
            "can: WARNING: bus load {:.1} % is above {:.0} %; frames will queue and arrive late",
            load * 100.0,
            BUS_LOAD_WARN * 100.0
        );
    }
    Ok(())
}

/// The controller's end of the CAN link.
pub struct ControllerCan {
    port: CanPort,
    wire: CanWire,
    asm: SensorAssembly,
    /// What was received and refused.
    pub counters: LinkCounters,
    counter: u8,
    out: [u8; 64],
    /// Whole sensor frames assembled so far.
    pub arrivals: u64,
    /// Command messages put on the bus so far.
    pub messages_sent: u64,
    /// Sensor messages received so far while a loss is planted, lost ones not counted.
    received: u64,
    /// `lose_sensor` is planted ([`crate::planted`]): messages it lost so far.
    planted_loss: Option<u64>,
}

impl ControllerCan {
    /// Opens `iface` for the controller.
    pub fn open(iface: &str, schedule: &Schedule) -> Result<Self> {
        let port = CanPort::open(iface)?;
        let wire = CanWire::new(schedule)?;
        warn_small_queue(&port, "controller");
        Ok(ControllerCan {
            port,
            wire,
            asm: SensorAssembly::default(),
            counters: LinkCounters::default(),
            counter: 0,
            out: [0; 64],
            arrivals: 0,
            messages_sent: 0,
            received: 0,
            planted_loss: None,
        })
    }

    /// Loses sensor messages as `lose_sensor` says ([`crate::planted`]).
    pub fn plant_loss(&mut self) {
        self.planted_loss = Some(0);
    }

    /// Sensor messages lost before they were read: the kernel's drops, and
    /// those a planted loss took.
    #[inline]
    pub fn dropped(&self) -> u64 {
        self.port.dropped() + self.planted_loss.unwrap_or(0)
    }

    /// Whether message `received` (0 the first) is one a planted loss takes.
    #[inline]
    fn lost_on_purpose(&mut self) -> bool {
        use crate::planted::{LOSE_SENSOR_FRAME, LOSE_SENSOR_FRAMES};
        let per_frame = self.wire.sensor.messages().count() as u64;
        let Some(n) = self.planted_loss.as_mut() else {
            return false;
        };
        let k = self.received + *n;
        let from = LOSE_SENSOR_FRAME * per_frame - 1;
        let lose = (from..from + LOSE_SENSOR_FRAMES * per_frame).contains(&k);
        *n += lose as u64;
        lose
    }

    /// The newest whole sensor frame waiting, if any.
    #[inline]
    pub fn poll(&mut self) -> Option<SensorFromBus> {
        let mut newest = None;
        while let Some(r) = self.port.recv() {
            // Only a planted loss counts sensor messages: no work in the loop otherwise.
            if self.planted_loss.is_some() && self.wire.sensor.messages().any(|m| m.id == r.id) {
                if self.lost_on_purpose() {
                    continue;
                }
                self.received += 1;
            }
            if let Some(f) = self.wire.sensor.take(&r, &mut self.asm, &mut self.counters) {
                self.arrivals += 1;
                // An older bad frame still taints the link check of the newest.
                let ok = f.link_ok && newest.map(|n: SensorFromBus| n.link_ok).unwrap_or(true);
                newest = Some(SensorFromBus { link_ok: ok, ..f });
            }
        }
        self.counters.dropped = self.dropped();
        newest
    }

    /// The E2E counter the next command message will carry.
    #[inline]
    pub fn next_counter(&self) -> u8 {
        self.counter.wrapping_add(1) & 0x0F
    }

    /// Sends the command answering sensor frame `cycle`.
    #[inline]
    pub fn send(&mut self, cycle: u64, current_cmd_a: &[f64; 4], failsafe: u8) {
        self.counter = self.counter.wrapping_add(1) & 0x0F;
        let faulted = self.wire.command_fault(cycle);
        if let Some((id, len)) = self.wire.command.encode(
            current_cmd_a,
            failsafe,
            cycle,
            self.counter,
            &mut self.counters,
            &mut self.out,
        ) {
            let mut data = self.out;
            faulted.apply(&mut data[..len]);
            self.messages_sent += send_faulted(
                &self.port,
                id,
                &data[..len],
                self.wire.command.message().size > 8,
                faulted,
                &mut self.counters.send_errors,
                None,
            ) as u64;
        }
    }
}

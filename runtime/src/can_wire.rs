//! The CAN wire model, once for the live bus (`crate::node::bus`) and for
//! replay: skyloop's DBC codecs of the schedule's layout, its bus load, what
//! the schedule's `[[can.fault]]` entries make of each message (how many
//! copies go out, a corrupted payload, a delay), and a sensor frame as it
//! comes off the wire. The live bus adds the socket and the clock; replay
//! feeds the same messages straight to the receiving codec.

use skyloop_core::channel::{SensorFrame, CHANNELS};
use skyloop_io::can::bench::FrameFault;
use skyloop_io::can::codec::Database;
use skyloop_io::can::e2e::LinkCounters;
use skyloop_io::can::protocol::{
    bus_load, CommandWire, SensorFromBus, SensorWire, MAX_SENSOR_MESSAGES,
};
use skyloop_io::can::SKYLOOP_DBC;

use crate::error::Result;
use skyloop_schedule::can::Message;
use skyloop_schedule::limits::PLANT_STEP_S;
use skyloop_schedule::{CanFault, CanFaultKind, Schedule};

/// The sensor and command codecs of the schedule's layout, from skyloop's DBC.
pub fn wires(schedule: &Schedule) -> Result<(SensorWire, CommandWire)> {
    let db = Database::parse(std::path::Path::new("io/dbc/skyloop.dbc"), SKYLOOP_DBC)?;
    let layout = schedule.can.layout;
    Ok((
        SensorWire::new(&db, layout)?,
        CommandWire::new(&db, layout)?,
    ))
}

/// The bus load: of an ECU's own bus, every message on its period; of
/// skyloop's link, its traffic at 1 kHz with the schedule's controller period.
pub fn load_of(schedule: &Schedule) -> Result<f64> {
    if let Some(plan) = &schedule.can.bus {
        return Ok(plan
            .loads(schedule.can.bitrate, schedule.can.data_bitrate)
            .iter()
            .sum());
    }
    let (s, c) = wires(schedule)?;
    let fd = schedule.can.layout.is_fd();
    let sensor: Vec<usize> = s.messages().map(|m| m.size).collect();
    let ctl_period = schedule.realtime.controller.period_ns as f64 * 1e-9;
    Ok(bus_load(
        &sensor,
        fd,
        PLANT_STEP_S,
        schedule.can.bitrate,
        schedule.can.data_bitrate,
    ) + bus_load(
        &[c.message().size],
        fd,
        ctl_period,
        schedule.can.bitrate,
        schedule.can.data_bitrate,
    ))
}

/// What a fault makes of one message: the one reading of [`CanFaultKind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Faulted {
    /// Copies that go out: 0 dropped (or bus-off), 2 duplicated, else 1.
    pub copies: u32,
    /// Its payload is corrupted.
    pub corrupt: bool,
    /// It goes out this late (ns).
    pub delay_ns: u64,
}

impl Faulted {
    /// What `fault` (none: a clean message) makes of a message.
    #[inline]
    pub fn of(fault: Option<CanFaultKind>) -> Faulted {
        let (copies, corrupt) = match fault {
            Some(CanFaultKind::Drop) | Some(CanFaultKind::BusOff) => (0, false),
            Some(CanFaultKind::Corrupt) => (1, true),
            Some(CanFaultKind::Duplicate) => (2, false),
            // The rest change a frame's content or period: see `frame_fault`.
            _ => (1, false),
        };
        let delay_ns = if let Some(CanFaultKind::Delay(ns)) = fault {
            ns
        } else {
            0
        };
        Faulted {
            copies,
            corrupt,
            delay_ns,
        }
    }

    /// Corrupts `payload` where the fault says so: one flipped bit, which its E2E check catches.
    #[inline]
    pub fn apply(self, payload: &mut [u8]) {
        if self.corrupt {
            payload[0] ^= 0x01;
        }
    }
}

/// What a fault makes of a frame's content, on an ECU's own bus.
#[inline]
pub fn frame_fault(fault: Option<CanFaultKind>) -> Option<FrameFault> {
    match fault? {
        CanFaultKind::Stuck(k) => Some(FrameFault::Stuck(k)),
        CanFaultKind::OutOfRange(k) => Some(FrameFault::OutOfRange(k)),
        CanFaultKind::CounterRepeat => Some(FrameFault::CounterRepeat),
        CanFaultKind::CounterJump => Some(FrameFault::CounterJump),
        CanFaultKind::WrongCrc => Some(FrameFault::WrongCrc),
        _ => None,
    }
}

/// Whether a bench message is due in `cycle` under `fault`: a `period` fault
/// sends it on the fault's period from its first cycle; otherwise it is due
/// when it is on its own period (`on_period`, [`BenchBus::is_due`](skyloop_io::can::bench::BenchBus::is_due)).
#[inline]
pub fn due(cycle: u64, on_period: bool, fault: Option<&CanFault>) -> bool {
    match fault {
        Some(CanFault {
            kind: CanFaultKind::Period(ms),
            from_cycle,
            ..
        }) => {
            let p = (*ms * 1_000_000 / (PLANT_STEP_S * 1e9).round() as u64).max(1);
            (cycle - from_cycle) % p == 0
        }
        _ => on_period,
    }
}

/// One sensor frame's messages as they go on the wire.
pub struct SensorMessages {
    frames: [([u8; 64], u16, usize); MAX_SENSOR_MESSAGES],
    n: usize,
    /// What the frame's fault makes of each message.
    pub faulted: Faulted,
}

impl SensorMessages {
    /// Each message: its payload, id and length.
    #[inline]
    pub fn iter(&self) -> impl Iterator<Item = (&[u8; 64], u16, usize)> {
        self.frames[..self.n]
            .iter()
            .map(|(data, id, len)| (data, *id, *len))
    }

    /// Whether the frame made no message (its values did not encode).
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
}

/// The wire of one end: both codecs and the schedule's faults.
pub struct CanWire {
    /// The sensor codec.
    pub sensor: SensorWire,
    /// The command codec.
    pub command: CommandWire,
    faults: Vec<CanFault>,
}

impl CanWire {
    /// The wire of `schedule`'s layout and faults.
    pub fn new(schedule: &Schedule) -> Result<CanWire> {
        let (sensor, command) = wires(schedule)?;
        Ok(CanWire {
            sensor,
            command,
            faults: schedule.can.faults.clone(),
        })
    }

    /// Sensor frame `cycle` as messages on the wire, its fault applied to
    /// each payload.
    #[inline]
    pub fn sensor_messages(
        &self,
        cycle: u64,
        values: &[f64; CHANNELS],
        valid: u32,
        counters: &mut LinkCounters,
    ) -> SensorMessages {
        let mut m = SensorMessages {
            frames: [([0; 64], 0, 0); MAX_SENSOR_MESSAGES],
            n: 0,
            faulted: Faulted::of(CanFault::at(&self.faults, Message::Sensor, cycle)),
        };
        m.n = self
            .sensor
            .encode(values, valid, cycle, counters, &mut m.frames);
        for (data, _, len) in m.frames.iter_mut().take(m.n) {
            m.faulted.apply(&mut data[..*len]);
        }
        m
    }

    /// What the schedule's faults make of the command answering frame `cycle`.
    #[inline]
    pub fn command_fault(&self, cycle: u64) -> Faulted {
        Faulted::of(CanFault::at(&self.faults, Message::Command, cycle))
    }
}

/// A whole sensor frame as it came off the wire: its time is its cycle's.
#[inline]
pub fn sensor_frame(f: &SensorFromBus) -> SensorFrame {
    SensorFrame {
        time_s: f.cycle as f64 * PLANT_STEP_S,
        values: f.values,
        valid: f.valid,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_fault_kind_reads_one_way() {
        assert_eq!(
            Faulted::of(None),
            Faulted {
                copies: 1,
                corrupt: false,
                delay_ns: 0
            }
        );
        assert_eq!(Faulted::of(Some(CanFaultKind::Drop)).copies, 0);
        assert_eq!(Faulted::of(Some(CanFaultKind::BusOff)).copies, 0);
        assert_eq!(Faulted::of(Some(CanFaultKind::Duplicate)).copies, 2);
        assert_eq!(
            Faulted::of(Some(CanFaultKind::Delay(5_000))),
            Faulted {
                copies: 1,
                corrupt: false,
                delay_ns: 5_000
            }
        );
        let mut payload = [0x10u8, 0x20];
        Faulted::of(Some(CanFaultKind::Corrupt)).apply(&mut payload);
        assert_eq!(payload, [0x11, 0x20]);
    }
}

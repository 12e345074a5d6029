//! `[can]`: the frame layout, bitrates, staleness and injected bus faults of
//! `transport = "can"`.

use serde::{Deserialize, Serialize};
use skyloop_core::params::{Checker, ParamError};
use skyloop_io::can::protocol::Layout;

use super::limits::{MAX_ENTRIES, STALE_MAX_US};
use super::realtime::{us_to_ns, window};

/// A fault on the CAN link, applied by the sender of `message` on cycles `from..=to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanFault {
    /// The message it acts on, at its sender.
    pub message: Message,
    /// What goes wrong.
    pub kind: CanFaultKind,
    /// First cycle.
    pub from_cycle: u64,
    /// Last cycle.
    pub to_cycle: u64,
}

/// What goes wrong on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CanFaultKind {
    /// Not sent.
    Drop,
    /// Sent this much later (ns).
    Delay(u64),
    /// A payload bit flipped after the CRC was computed.
    Corrupt,
    /// Sent twice.
    Duplicate,
    /// The sending node is bus-off: it sends nothing at all.
    BusOff,
}

impl CanFault {
    /// The fault acting on `message` on `cycle`.
    #[inline]
    pub fn at(faults: &[CanFault], message: Message, cycle: u64) -> Option<CanFaultKind> {
        faults
            .iter()
            .find(|f| f.message == message && (f.from_cycle..=f.to_cycle).contains(&cycle))
            .map(|f| f.kind)
    }
}

/// The CAN part of a schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct CanSettings {
    /// Frame layout.
    pub layout: Layout,
    /// Nominal bitrate (bit/s).
    pub bitrate: f64,
    /// CAN FD data-phase bitrate (bit/s).
    pub data_bitrate: f64,
    /// A command older than this at the plant is stale (ns).
    pub stale_after_ns: u64,
    /// Injected bus faults.
    pub faults: Vec<CanFault>,
}

/// The `[can]` table.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CanTable {
    #[serde(default)]
    layout: Layout,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    bitrate: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    data_bitrate: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stale_after_us: Option<u64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    fault: Vec<RawCanFault>,
}

/// The two messages of the link, each with its own sender.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Message {
    /// The sensor frame, sent by the plant.
    Sensor,
    /// The damper command, sent by the controller.
    Command,
}

/// A `[[can.fault]]` entry, by its `kind`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum RawCanFault {
    Drop {
        message: Message,
        from_cycle: u64,
        to_cycle: u64,
    },
    Delay {
        message: Message,
        from_cycle: u64,
        to_cycle: u64,
        delay_us: u64,
    },
    Corrupt {
        message: Message,
        from_cycle: u64,
        to_cycle: u64,
    },
    Duplicate {
        message: Message,
        from_cycle: u64,
        to_cycle: u64,
    },
    BusOff {
        message: Message,
        from_cycle: u64,
        to_cycle: u64,
    },
}

impl CanTable {
    /// Checks the table.
    pub fn check(&self, c: &Checker<'_>) -> Result<CanSettings, ParamError> {
        let cc = c.table("can");
        let bitrate = cc.within(
            "bitrate",
            self.bitrate.unwrap_or(1_000_000.0),
            10_000.0,
            1_000_000.0,
        )?;
        let data_bitrate = cc.within(
            "data_bitrate",
            self.data_bitrate.unwrap_or(5_000_000.0),
            bitrate,
            8_000_000.0,
        )?;
        if self.fault.len() > MAX_ENTRIES {
            return Err(cc.error(
                "fault",
                format!("at most {MAX_ENTRIES} entries, got {}", self.fault.len()),
            ));
        }
        let mut faults = Vec::with_capacity(self.fault.len());
        for (k, f) in self.fault.iter().enumerate() {
            let fc = cc.table(&format!("fault[{k}]"));
            let (message, from, to, kind) = match *f {
                RawCanFault::Drop {
                    message,
                    from_cycle,
                    to_cycle,
                } => (message, from_cycle, to_cycle, CanFaultKind::Drop),
                RawCanFault::Delay {
                    message,
                    from_cycle,
                    to_cycle,
                    delay_us,
                } => {
                    // Up to the longest staleness limit, so a delay can make a frame stale.
                    (
                        message,
                        from_cycle,
                        to_cycle,
                        CanFaultKind::Delay(us_to_ns(&fc, "delay_us", delay_us, 1, STALE_MAX_US)?),
                    )
                }
                RawCanFault::Corrupt {
                    message,
                    from_cycle,
                    to_cycle,
                } => (message, from_cycle, to_cycle, CanFaultKind::Corrupt),
                RawCanFault::Duplicate {
                    message,
                    from_cycle,
                    to_cycle,
                } => (message, from_cycle, to_cycle, CanFaultKind::Duplicate),
                RawCanFault::BusOff {
                    message,
                    from_cycle,
                    to_cycle,
                } => (message, from_cycle, to_cycle, CanFaultKind::BusOff),
            };
            let (from_cycle, to_cycle) = window(&fc, from, to)?;
            faults.push(CanFault {
                message,
                kind,
                from_cycle,
                to_cycle,
            });
        }
        Ok(CanSettings {
            layout: self.layout,
            bitrate,
            data_bitrate,
            stale_after_ns: us_to_ns(
                &cc,
                "stale_after_us",
                self.stale_after_us.unwrap_or(50_000),
                1,
                STALE_MAX_US,
            )?,
            faults,
        })
    }
}

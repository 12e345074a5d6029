//! `[can]`: the frame layout, bitrates, staleness and injected bus faults of
//! `transport = "can"`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use skyloop_core::params::{Checker, ParamError};
use skyloop_io::can::plan::{BusConfig, BusPlan, E2eConfig, DEFAULT_TIMEOUT_PERIODS};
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
    /// The device under test's own bus (`[can] dbc`), resolved; none for
    /// skyloop's own link (`io/dbc/skyloop.dbc`).
    pub bus: Option<BusPlan>,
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
    #[serde(default, skip_serializing_if = "Option::is_none")]
    dbc: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ecu: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    answers: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    timeout_periods: Option<f64>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    map: BTreeMap<String, String>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    signals: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    period_ms: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    e2e: BTreeMap<String, E2eConfig>,
}

/// The line of a `[can]` key that [`skyloop_core::params::key_line`] cannot
/// find: one quoted with a dot inside, `map."BodyAcc.AccZ_FL"`.
fn quoted_key_line(text: &str, key: &str) -> Option<usize> {
    let quoted = key.split('"').nth(1)?;
    let want = format!("\"{quoted}\"");
    text.lines()
        .position(|l| {
            l.trim_start()
                .strip_prefix(&want)
                .is_some_and(|r| r.trim_start().starts_with('='))
        })
        .map(|i| i + 1)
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
    /// Makes the DBC's path absolute from `dir`, the schedule's folder.
    pub(crate) fn anchor(&mut self, dir: &Path) {
        if let Some(p) = &mut self.dbc {
            *p = super::absolute(dir, p);
        }
    }

    /// The device under test's bus, when `[can] dbc` names one.
    fn bus(&self, cc: &Checker<'_>, text: &str) -> Result<Option<BusPlan>, ParamError> {
        let Some(dbc) = &self.dbc else {
            for (key, set) in [
                ("ecu", self.ecu.is_some()),
                ("answers", self.answers.is_some()),
                ("timeout_periods", self.timeout_periods.is_some()),
                ("map", !self.map.is_empty()),
                ("signals", !self.signals.is_empty()),
                ("period_ms", !self.period_ms.is_empty()),
                ("e2e", !self.e2e.is_empty()),
            ] {
                if set {
                    return Err(cc.error(
                        key,
                        "is for a device under test's own DBC: name it with [can] dbc = \"PATH\"",
                    ));
                }
            }
            return Ok(None);
        };
        let ecu = self.ecu.clone().ok_or_else(|| {
            cc.error(
                "ecu",
                "[can] dbc needs the DBC node that is the device under test: ecu = \"NODE\"",
            )
        })?;
        let config = BusConfig {
            dbc: dbc.clone(),
            ecu,
            map: self.map.clone(),
            signals: self.signals.clone(),
            period_ms: self.period_ms.clone(),
            e2e: self.e2e.clone(),
            answers: self.answers.clone(),
            timeout_periods: cc.within(
                "timeout_periods",
                self.timeout_periods.unwrap_or(DEFAULT_TIMEOUT_PERIODS),
                1.0,
                100.0,
            )?,
            ..BusConfig::default()
        };
        BusPlan::resolve(&config).map(Some).map_err(|e| {
            let mut pe = cc.error(&e.key, e.problem);
            if pe.line.is_none() {
                pe.line = quoted_key_line(text, &e.key);
            }
            pe
        })
    }

    /// Checks the table.
    pub fn check(&self, c: &Checker<'_>, text: &str) -> Result<CanSettings, ParamError> {
        let cc = c.table("can");
        let bus = self.bus(&cc, text)?;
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
            bus,
        })
    }
}

//! `[can]`: the frame layout, bitrates, staleness and injected bus faults of
//! `transport = "can"`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use skyloop_core::params::{Checker, ParamError};
use skyloop_io::can::plan::{
    BusConfig, BusPlan, E2eConfig, Sender, Source, DEFAULT_TIMEOUT_PERIODS,
};
use skyloop_io::can::protection::Protection;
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
    /// The signal (its index in the message) keeps the value it had when the fault began.
    Stuck(usize),
    /// The signal goes out at a raw value beyond its range.
    OutOfRange(usize),
    /// The E2E counter does not advance.
    CounterRepeat,
    /// The E2E counter skips one value.
    CounterJump,
    /// The CRC goes out wrong, the payload right.
    WrongCrc,
    /// The message goes out every this many ms instead of its period.
    Period(u64),
}

impl CanFault {
    /// The entry acting on `message` on `cycle`.
    #[inline]
    pub fn entry_at(faults: &[CanFault], message: Message, cycle: u64) -> Option<&CanFault> {
        faults
            .iter()
            .find(|f| f.message == message && (f.from_cycle..=f.to_cycle).contains(&cycle))
    }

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
    /// Residual signals set to other values over cycle windows (`[[can.set]]`).
    pub sets: Vec<SignalSet>,
}

/// A residual signal set to `value` (its own unit) on cycles `from..=to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalSet {
    /// The message, its index in the bus plan.
    pub message: usize,
    /// The signal, its index in the message.
    pub signal: usize,
    /// The value meanwhile.
    pub value: f64,
    /// First cycle.
    pub from_cycle: u64,
    /// Last cycle.
    pub to_cycle: u64,
}

/// A `[[can.set]]` entry.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSignalSet {
    signal: String,
    value: f64,
    from_cycle: u64,
    to_cycle: u64,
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
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    set: Vec<RawSignalSet>,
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

/// The message a fault acts on, at its sender.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// skyloop's sensor frame, sent by the plant.
    Sensor,
    /// skyloop's damper command, sent by the controller.
    Command,
    /// A message the bench sends on an ECU's own bus, its index in the plan.
    Bus(usize),
}

/// A `[[can.fault]]` entry, by its `kind`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum RawCanFault {
    Drop {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    Delay {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
        delay_us: u64,
    },
    Corrupt {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    Duplicate {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    BusOff {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    Stuck {
        message: String,
        signal: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    OutOfRange {
        message: String,
        signal: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    CounterRepeat {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    CounterJump {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    WrongCrc {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
    },
    Period {
        message: String,
        from_cycle: u64,
        to_cycle: u64,
        period_ms: u64,
    },
}

impl RawCanFault {
    fn message(&self) -> &str {
        match self {
            RawCanFault::Drop { message, .. }
            | RawCanFault::Delay { message, .. }
            | RawCanFault::Corrupt { message, .. }
            | RawCanFault::Duplicate { message, .. }
            | RawCanFault::BusOff { message, .. }
            | RawCanFault::Stuck { message, .. }
            | RawCanFault::OutOfRange { message, .. }
            | RawCanFault::CounterRepeat { message, .. }
            | RawCanFault::CounterJump { message, .. }
            | RawCanFault::WrongCrc { message, .. }
            | RawCanFault::Period { message, .. } => message,
        }
    }

    fn window(&self) -> (u64, u64) {
        match *self {
            RawCanFault::Drop {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::Delay {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::Corrupt {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::Duplicate {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::BusOff {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::Stuck {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::OutOfRange {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::CounterRepeat {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::CounterJump {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::WrongCrc {
                from_cycle,
                to_cycle,
                ..
            }
            | RawCanFault::Period {
                from_cycle,
                to_cycle,
                ..
            } => (from_cycle, to_cycle),
        }
    }

    /// Checks the entry against the link: skyloop's (`sensor`, `command`) or an ECU's bus.
    fn check(&self, fc: &Checker<'_>, bus: Option<&BusPlan>) -> Result<CanFault, ParamError> {
        let name = self.message();
        let message = match (name, bus) {
            ("sensor", None) => Message::Sensor,
            ("command", None) => Message::Command,
            (_, None) => {
                return Err(fc.error(
                    "message",
                    format!("`{name}`: skyloop's link has the messages `sensor` and `command`"),
                ))
            }
            (_, Some(plan)) => {
                let i = plan
                    .messages
                    .iter()
                    .position(|m| m.codec.name == name && m.sender == Sender::Bench)
                    .ok_or_else(|| {
                        let sent: Vec<&str> = plan
                            .messages
                            .iter()
                            .filter(|m| m.sender == Sender::Bench)
                            .map(|m| m.codec.name.as_str())
                            .collect();
                        fc.error(
                            "message",
                            format!(
                                "`{name}` is no message the bench sends to {}; it sends {}",
                                plan.ecu,
                                sent.join(", ")
                            ),
                        )
                    })?;
                Message::Bus(i)
            }
        };
        let signal = |signal: &str| -> Result<usize, ParamError> {
            let Message::Bus(i) = message else {
                return Err(fc.error("kind", "signal faults are for an ECU's own bus ([can] dbc)"));
            };
            let m = &bus.expect("a bus message").messages[i];
            let k = m
                .codec
                .signal(signal)
                .map_err(|e| fc.error("signal", e.to_string()))?;
            if !matches!(
                m.sources[k],
                Source::Plant { .. } | Source::Set(_) | Source::Start(_)
            ) {
                return Err(fc.error("signal", format!("`{signal}` is the protection's: use counter_repeat, counter_jump or wrong_crc")));
            }
            Ok(k)
        };
        let protected = |what: &str| -> Result<(), ParamError> {
            match message {
                Message::Bus(i)
                    if bus.expect("a bus message").messages[i].protection != Protection::None =>
                {
                    Ok(())
                }
                _ => Err(fc.error(
                    "kind",
                    format!("{what} is for a message of an ECU's own bus that has E2E protection"),
                )),
            }
        };
        let kind = match self {
            RawCanFault::Drop { .. } => CanFaultKind::Drop,
            // Up to the longest staleness limit, so a delay can make a frame stale.
            RawCanFault::Delay { delay_us, .. } => {
                CanFaultKind::Delay(us_to_ns(fc, "delay_us", *delay_us, 1, STALE_MAX_US)?)
            }
            RawCanFault::Corrupt { .. } => CanFaultKind::Corrupt,
            RawCanFault::Duplicate { .. } => CanFaultKind::Duplicate,
            RawCanFault::BusOff { .. } => CanFaultKind::BusOff,
            RawCanFault::Stuck { signal: s, .. } => CanFaultKind::Stuck(signal(s)?),
            RawCanFault::OutOfRange { signal: s, .. } => CanFaultKind::OutOfRange(signal(s)?),
            RawCanFault::CounterRepeat { .. } => {
                protected("counter_repeat")?;
                CanFaultKind::CounterRepeat
            }
            RawCanFault::CounterJump { .. } => {
                protected("counter_jump")?;
                CanFaultKind::CounterJump
            }
            RawCanFault::WrongCrc { .. } => {
                protected("wrong_crc")?;
                CanFaultKind::WrongCrc
            }
            RawCanFault::Period { period_ms, .. } => {
                if !matches!(message, Message::Bus(_)) {
                    return Err(fc.error("kind", "period is for a message of an ECU's own bus"));
                }
                CanFaultKind::Period(fc.count("period_ms", *period_ms, 1, 10_000)?)
            }
        };
        let (from, to) = self.window();
        let (from_cycle, to_cycle) = window(fc, from, to)?;
        Ok(CanFault {
            message,
            kind,
            from_cycle,
            to_cycle,
        })
    }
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

    /// `[[can.set]]`: residual signals of the bus, by cycle window.
    fn sets(&self, cc: &Checker<'_>, bus: Option<&BusPlan>) -> Result<Vec<SignalSet>, ParamError> {
        if self.set.len() > MAX_ENTRIES {
            return Err(cc.error(
                "set",
                format!("at most {MAX_ENTRIES} entries, got {}", self.set.len()),
            ));
        }
        let mut out = Vec::with_capacity(self.set.len());
        for (k, e) in self.set.iter().enumerate() {
            let sc = cc.table(&format!("set[{k}]"));
            let Some(plan) = bus else {
                return Err(sc.error(
                    "signal",
                    "sets a residual signal of an ECU's own bus ([can] dbc)",
                ));
            };
            let (m, s) = e
                .signal
                .split_once('.')
                .ok_or_else(|| sc.error("signal", "write it as \"Message.Signal\""))?;
            let message = plan
                .messages
                .iter()
                .position(|x| x.codec.name == m && x.sender == Sender::Bench)
                .ok_or_else(|| {
                    sc.error(
                        "signal",
                        format!("`{m}` is no message the bench sends to {}", plan.ecu),
                    )
                })?;
            let pm = &plan.messages[message];
            let signal = pm
                .codec
                .signal(s)
                .map_err(|e| sc.error("signal", e.to_string()))?;
            if !matches!(pm.sources[signal], Source::Set(_) | Source::Start(_)) {
                return Err(sc.error("signal", format!("`{}` comes from the plant or the protection; a residual signal is one nothing maps", e.signal)));
            }
            let sig = &pm.codec.signals[signal];
            if !sig.admits(e.value) {
                return Err(sc.error(
                    "value",
                    format!(
                        "{} is outside [{}, {}] {}",
                        e.value, sig.min, sig.max, sig.unit
                    ),
                ));
            }
            let (from_cycle, to_cycle) = window(&sc, e.from_cycle, e.to_cycle)?;
            out.push(SignalSet {
                message,
                signal,
                value: e.value,
                from_cycle,
                to_cycle,
            });
        }
        Ok(out)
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
        let faults = self
            .fault
            .iter()
            .enumerate()
            .map(|(k, f)| f.check(&cc.table(&format!("fault[{k}]")), bus.as_ref()))
            .collect::<Result<Vec<_>, _>>()?;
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
            sets: self.sets(&cc, bus.as_ref())?,
            faults,
            bus,
        })
    }
}

//! The bus plan: a device under test's own DBC, resolved against the
//! schedule's `[can]` mapping into what the bench does with each message.
//!
//! Every message the DBC says the ECU receives, the bench sends (the residual
//! bus), on its own period: each signal from a plant quantity where the
//! schedule maps one, else from `[can.signals]`, else from the DBC's
//! `GenSigStartValue`; its E2E counter and CRC computed for each frame. Every
//! message the ECU sends, the bench receives, checks and records; the one
//! whose signals are mapped to the four damper currents is the command.
//!
//! Everything that can be wrong is found here, before a run starts, and named
//! by the schedule key and, where it can be, the DBC line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use skyloop_core::channel::{Channel, CHANNELS};
use skyloop_core::signals::{signal, SIGNALS};

use super::codec::{Database, MessageCodec, SignalCodec};
use super::protection::{self, CrcParams, Protection};
use super::protocol::frame_bits;
use super::units::{dbc_unit, quantity_dimension, Dimension};

/// The damper currents' quantities, fl, fr, rl, rr.
pub const CURRENTS: [&str; 4] = [
    "current_fl_a",
    "current_fr_a",
    "current_rl_a",
    "current_rr_a",
];

/// The ECU's fail-safe code (0: control active), a quantity of the command.
pub const FAILSAFE: &str = "failsafe";

/// How many periods a received message may be missing before it is late.
pub const DEFAULT_TIMEOUT_PERIODS: f64 = 2.5;

/// The plant step the bench sends on (ns): every period is a whole number of them.
const STEP_NS: u64 = 1_000_000;

/// Data-ID use of AUTOSAR E2E Profile 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DataIdMode {
    /// Both bytes of the data ID, low byte first, in every CRC.
    #[default]
    Both,
    /// The low byte alone, for 8-bit data IDs.
    Low,
    /// The low byte when the counter is even, the high byte when it is odd.
    Alternating,
}

/// `[can.e2e.MESSAGE]`: how a message is protected, by its `profile`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "profile", rename_all = "snake_case", deny_unknown_fields)]
pub enum E2eConfig {
    /// Unprotected.
    None,
    /// skyloop's own scheme (`io/dbc/skyloop.dbc`).
    Skyloop {
        /// The counter signal.
        counter: String,
        /// The CRC signal.
        crc: String,
    },
    /// AUTOSAR E2E Profile 1.
    Profile1 {
        /// The counter signal.
        counter: String,
        /// The CRC signal.
        crc: String,
        /// The data ID.
        data_id: u16,
        /// How the data ID enters the CRC.
        #[serde(default)]
        data_id_mode: DataIdMode,
    },
    /// AUTOSAR E2E Profile 2.
    Profile2 {
        /// The counter signal.
        counter: String,
        /// The CRC signal.
        crc: String,
        /// The data ID of each counter value, 16 of them.
        data_ids: Vec<u8>,
    },
    /// A supplier's own counter and CRC-8.
    Custom {
        /// The counter signal.
        counter: String,
        /// The CRC signal.
        crc: String,
        /// The CRC's polynomial.
        poly: u8,
        /// Its start value.
        #[serde(default)]
        init: u8,
        /// Its final XOR.
        #[serde(default)]
        xorout: u8,
        /// Input and output reflected.
        #[serde(default)]
        reflect: bool,
        /// The CAN id (low byte, high byte) goes into the CRC first.
        #[serde(default)]
        over_id: bool,
    },
}

impl E2eConfig {
    /// Its name, as printed.
    pub fn name(&self) -> &'static str {
        match self {
            E2eConfig::None => "none",
            E2eConfig::Skyloop { .. } => "skyloop",
            E2eConfig::Profile1 { .. } => "profile1",
            E2eConfig::Profile2 { .. } => "profile2",
            E2eConfig::Custom { .. } => "custom",
        }
    }

    /// The counter and CRC signals it names.
    pub fn signals(&self) -> Option<(&str, &str)> {
        match self {
            E2eConfig::None => None,
            E2eConfig::Skyloop { counter, crc }
            | E2eConfig::Profile1 { counter, crc, .. }
            | E2eConfig::Profile2 { counter, crc, .. }
            | E2eConfig::Custom { counter, crc, .. } => Some((counter, crc)),
        }
    }
}

/// The bus part of `[can]`, as the schedule gives it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BusConfig {
    /// The DBC file (absolute).
    pub dbc: PathBuf,
    /// The DBC node that is the device under test.
    pub ecu: String,
    /// `"Message.Signal"` to a plant quantity or a command quantity.
    pub map: BTreeMap<String, String>,
    /// `"Message.Signal"` to a constant, in the signal's own unit.
    pub signals: BTreeMap<String, f64>,
    /// Message to its period (ms), over the DBC's.
    pub period_ms: BTreeMap<String, f64>,
    /// Message to its protection.
    pub e2e: BTreeMap<String, E2eConfig>,
    /// The message the ECU's command answers (frame-triggered ECUs).
    pub answers: Option<String>,
    /// Periods a received message may be missing before it is late.
    pub timeout_periods: f64,
    /// Signals skyloop's own link writes itself (see [`Source::Link`]), by `"Message.Signal"`.
    pub link_fields: Vec<(String, LinkField)>,
    /// Messages of the DBC left off the bus.
    pub skip: Vec<String>,
}

/// Who puts a message on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sender {
    /// skyloop: the residual bus, every message the ECU receives.
    Bench,
    /// The device under test.
    Ecu,
}

/// Where a signal's value comes from, or what is done with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// A plant signal, its index in [`SIGNALS`]: a sensor channel (the first
    /// [`CHANNELS`]) as the sensor frame measured it, any other as the plant's
    /// state gives it. The bus value is the SI value divided by `si_per_unit`.
    Plant {
        /// The signal.
        quantity: usize,
        /// SI units in one of the signal's units.
        si_per_unit: f64,
    },
    /// Set by the schedule (`[can.signals]`), in the signal's unit.
    Set(f64),
    /// The DBC's start value (physical).
    Start(f64),
    /// The E2E counter.
    Counter,
    /// The E2E CRC.
    Crc,
    /// A damper current of the command, fl, fr, rl, rr.
    Current {
        /// The corner.
        corner: usize,
        /// Amperes in one of the signal's units.
        si_per_unit: f64,
    },
    /// The ECU's fail-safe code.
    Failsafe,
    /// Received and recorded; nothing acts on it.
    Observed,
    /// A field of skyloop's own link, which its codec writes.
    Link(LinkField),
}

/// The fields of skyloop's own link beyond signals and protection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkField {
    /// The valid bits of the message's channels.
    Valid,
    /// The plant cycle (its low 16 or 32 bits).
    Cycle,
    /// The sensor frame a command answers.
    Answers,
    /// Carried by the DBC, written as 0.
    Unused,
}

/// One message of the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedMessage {
    /// Its codec.
    pub codec: MessageCodec,
    /// Who sends it.
    pub sender: Sender,
    /// Its period (ns).
    pub period_ns: u64,
    /// Where the period comes from.
    pub period_from: &'static str,
    /// Its protection, as the schedule names it.
    pub e2e: E2eConfig,
    /// Its protection, resolved against its signals.
    pub protection: Protection,
    /// Each signal's source, in the codec's order.
    pub sources: Vec<Source>,
}

/// The resolved bus.
#[derive(Debug, Clone, PartialEq)]
pub struct BusPlan {
    /// The DBC file.
    pub dbc: PathBuf,
    /// The ECU's node.
    pub ecu: String,
    /// Messages the bench sends, then those it receives, each in DBC order.
    pub messages: Vec<PlannedMessage>,
    /// Index of the command message.
    pub command: usize,
    /// Index of the message the command answers, when the ECU is frame-triggered.
    pub answers: Option<usize>,
    /// Periods a received message may be missing before it is late.
    pub timeout_periods: f64,
    /// Signals the ECU receives that nothing maps or sets.
    pub warnings: Vec<String>,
}

/// What is wrong with the bus, under a schedule key (relative to `[can]`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlanError {
    /// The key: `dbc`, `ecu`, `map."Msg.Signal"`, `period_ms.Msg`, ...
    pub key: String,
    /// What is wrong, with the DBC file and line where it can.
    pub problem: String,
}

fn err(key: impl Into<String>, problem: impl Into<String>) -> PlanError {
    PlanError {
        key: key.into(),
        problem: problem.into(),
    }
}

/// `file:line` of a place in the DBC.
fn at(dbc: &Path, line: Option<usize>) -> String {
    match line {
        Some(l) => format!("{}:{l}", dbc.display()),
        None => dbc.display().to_string(),
    }
}

/// The plant quantity a bench message can carry, by name: any of the plant's
/// signals ([`SIGNALS`]), its index there.
pub fn plant_quantity(name: &str) -> Option<usize> {
    signal(name)
}

/// Whether any bench message carries a plant signal beyond the sensor channels.
pub fn needs_plant_state(plan: &BusPlan) -> bool {
    plan.messages.iter().any(|m| {
        m.sources
            .iter()
            .any(|s| matches!(*s, Source::Plant { quantity, .. } if quantity >= CHANNELS))
    })
}

/// Splits `"Message.Signal"`.
fn split_key(key: &str) -> Option<(&str, &str)> {
    key.split_once('.')
}

impl BusPlan {
    /// Reads the DBC and resolves the schedule's mapping against it.
    pub fn resolve(config: &BusConfig) -> Result<BusPlan, PlanError> {
        let db = Database::load(&config.dbc).map_err(|e| err("dbc", e.to_string()))?;
        Self::resolve_in(&db, config)
    }

    /// Resolves the mapping against a parsed DBC.
    pub fn resolve_in(db: &Database, config: &BusConfig) -> Result<BusPlan, PlanError> {
        let dbc = &config.dbc;
        let ecu = config.ecu.as_str();
        let is_ecu_node = db.messages.iter().any(|m| {
            m.transmitter.as_deref() == Some(ecu)
                || m.signals
                    .iter()
                    .any(|s| s.receivers.iter().any(|r| r == ecu))
        });
        if !is_ecu_node {
            return Err(err(
                "ecu",
                format!(
                    "{}: no message is sent or received by node `{ecu}`",
                    dbc.display()
                ),
            ));
        }
        // Every key names a message and a signal that exist.
        let lookup = |table: &str, key: &str| -> Result<(usize, usize), PlanError> {
            let full = format!("{table}.\"{key}\"");
            let (m, s) =
                split_key(key).ok_or_else(|| err(&full, "write the key as \"Message.Signal\""))?;
            let mi = db
                .messages
                .iter()
                .position(|x| x.name == m)
                .ok_or_else(|| err(&full, format!("{}: no message `{m}`", dbc.display())))?;
            let msg = &db.messages[mi];
            let si = msg
                .signals
                .iter()
                .position(|x| x.name == s)
                .ok_or_else(|| {
                    err(
                        &full,
                        format!("{}: message `{m}` has no signal `{s}`", at(dbc, msg.line)),
                    )
                })?;
            Ok((mi, si))
        };
        for (name, table) in [("period_ms", &config.period_ms)] {
            for m in table.keys() {
                if !db.messages.iter().any(|x| &x.name == m) {
                    return Err(err(
                        format!("{name}.{m}"),
                        format!("{}: no message `{m}`", dbc.display()),
                    ));
                }
            }
        }
        for m in config.e2e.keys() {
            if !db.messages.iter().any(|x| &x.name == m) {
                return Err(err(
                    format!("e2e.{m}"),
                    format!("{}: no message `{m}`", dbc.display()),
                ));
            }
        }
        let mut mapped: BTreeMap<(usize, usize), (&str, &str)> = BTreeMap::new();
        for (key, q) in &config.map {
            let place = lookup("map", key)?;
            mapped.insert(place, (key.as_str(), q.as_str()));
        }
        let mut set: BTreeMap<(usize, usize), f64> = BTreeMap::new();
        for (key, &v) in &config.signals {
            let place = lookup("signals", key)?;
            if mapped.contains_key(&place) {
                return Err(err(
                    format!("signals.\"{key}\""),
                    format!("`{key}` is mapped in [can.map] as well: one source per signal"),
                ));
            }
            set.insert(place, v);
        }
        let mut messages = Vec::new();
        let mut warnings = Vec::new();
        let mut current_at: [Option<(String, String)>; 4] = Default::default();
        let mut failsafe_at: Option<String> = None;
        for pass in [Sender::Bench, Sender::Ecu] {
            for (mi, m) in db.messages.iter().enumerate() {
                if config.skip.contains(&m.name) {
                    continue;
                }
                let sent_by_ecu = m.transmitter.as_deref() == Some(ecu);
                let received_by_ecu = !sent_by_ecu
                    && m.signals
                        .iter()
                        .any(|s| s.receivers.iter().any(|r| r == ecu));
                let sender = match (sent_by_ecu, received_by_ecu) {
                    (true, _) => Sender::Ecu,
                    (false, true) => Sender::Bench,
                    (false, false) => {
                        if pass == Sender::Bench
                            && (mapped.keys().any(|&(x, _)| x == mi)
                                || set.keys().any(|&(x, _)| x == mi))
                        {
                            return Err(err(
                                "ecu",
                                format!(
                                    "{}: message `{}` is neither sent nor received by `{ecu}`, yet the schedule maps or sets its signals",
                                    at(dbc, m.line),
                                    m.name
                                ),
                            ));
                        }
                        continue;
                    }
                };
                if sender != pass {
                    continue;
                }
                let e2e = config.e2e.get(&m.name).cloned().unwrap_or(E2eConfig::None);
                let (period_ns, period_from) = period_of(dbc, m, config)?;
                let e2e_signals = match e2e.signals() {
                    Some((c, r)) => {
                        let find = |what: &str, n: &str| {
                            m.signal(n).map_err(|_| {
                                err(
                                    format!("e2e.{}.{what}", m.name),
                                    format!(
                                        "{}: message `{}` has no signal `{n}`",
                                        at(dbc, m.line),
                                        m.name
                                    ),
                                )
                            })
                        };
                        Some((find("counter", c)?, find("crc", r)?))
                    }
                    None => None,
                };
                let mut sources = Vec::with_capacity(m.signals.len());
                for (si, s) in m.signals.iter().enumerate() {
                    let place = (mi, si);
                    if let Some((c, r)) = e2e_signals {
                        if si == c || si == r {
                            if let Some((key, _)) = mapped.get(&place) {
                                return Err(err(
                                    format!("map.\"{key}\""),
                                    format!("`{key}` is the E2E {} of [can.e2e.{}]: the protection writes it", if si == c { "counter" } else { "CRC" }, m.name),
                                ));
                            }
                            if set.contains_key(&place) {
                                return Err(err(
                                    format!("signals.\"{}.{}\"", m.name, s.name),
                                    format!("`{}.{}` is the E2E {} of [can.e2e.{}]: the protection writes it", m.name, s.name, if si == c { "counter" } else { "CRC" }, m.name),
                                ));
                            }
                            sources.push(if si == c {
                                Source::Counter
                            } else {
                                Source::Crc
                            });
                            continue;
                        }
                    }
                    if let Some((_, f)) = config
                        .link_fields
                        .iter()
                        .find(|(n, _)| *n == format!("{}.{}", m.name, s.name))
                    {
                        sources.push(Source::Link(*f));
                        continue;
                    }
                    let source = match (sender, mapped.get(&place)) {
                        (Sender::Bench, Some(&(key, q))) => {
                            let quantity = plant_quantity(q).ok_or_else(|| {
                                err(
                                    format!("map.\"{key}\""),
                                    format!("`{q}` is no plant quantity the bench sends; use one of the plant's signals: {}", SIGNALS.map(|s| s.0).join(", ")),
                                )
                            })?;
                            Source::Plant {
                                quantity,
                                si_per_unit: unit_factor(dbc, m, s, key, q)?,
                            }
                        }
                        (Sender::Ecu, Some(&(key, q))) => {
                            if let Some(corner) = CURRENTS.iter().position(|&c| c == q) {
                                if let Some((other, _)) = &current_at[corner] {
                                    return Err(err(
                                        format!("map.\"{key}\""),
                                        format!("`{q}` is mapped from `{other}` already: one signal per current"),
                                    ));
                                }
                                current_at[corner] = Some((key.to_string(), m.name.clone()));
                                Source::Current {
                                    corner,
                                    si_per_unit: unit_factor(dbc, m, s, key, q)?,
                                }
                            } else if q == FAILSAFE {
                                if let Some(other) = &failsafe_at {
                                    return Err(err(
                                        format!("map.\"{key}\""),
                                        format!("`{FAILSAFE}` is mapped from `{other}` already"),
                                    ));
                                }
                                failsafe_at = Some(key.to_string());
                                Source::Failsafe
                            } else {
                                return Err(err(
                                    format!("map.\"{key}\""),
                                    format!(
                                        "`{}` is sent by the ECU: map it to {} or {FAILSAFE}",
                                        m.name,
                                        CURRENTS.join(", ")
                                    ),
                                ));
                            }
                        }
                        (Sender::Bench, None) => match set.get(&place) {
                            Some(&v) => {
                                let key = format!("signals.\"{}.{}\"", m.name, s.name);
                                if !s.admits(v) {
                                    return Err(err(
                                        key,
                                        format!(
                                            "{v} is outside the signal's range [{}, {}] {} ({})",
                                            s.min,
                                            s.max,
                                            s.unit,
                                            at(dbc, s.line)
                                        ),
                                    ));
                                }
                                Source::Set(v)
                            }
                            None => {
                                let start = s.start_raw.unwrap_or(0.0) * s.factor + s.offset;
                                warnings.push(format!(
                                    "{}.{} is received by {ecu} but nothing maps or sets it: it stays at its start value {start} {} ({})",
                                    m.name,
                                    s.name,
                                    s.unit,
                                    at(dbc, s.line)
                                ));
                                Source::Start(start)
                            }
                        },
                        (Sender::Ecu, None) => {
                            if set.contains_key(&place) {
                                return Err(err(
                                    format!("signals.\"{}.{}\"", m.name, s.name),
                                    format!(
                                        "`{}` is sent by the ECU: the bench sets no signal of it",
                                        m.name
                                    ),
                                ));
                            }
                            Source::Observed
                        }
                    };
                    sources.push(source);
                }
                check_overlap(dbc, m)?;
                let protection = protection_of(&e2e, e2e_signals, m)?;
                messages.push(PlannedMessage {
                    codec: m.clone(),
                    sender,
                    period_ns,
                    period_from,
                    e2e,
                    protection,
                    sources,
                });
            }
        }
        let missing: Vec<&str> = (0..4)
            .filter(|&c| current_at[c].is_none())
            .map(|c| CURRENTS[c])
            .collect();
        if !missing.is_empty() {
            return Err(err(
                "map",
                format!(
                    "map the damper currents from the ECU's command signals: {} not mapped",
                    missing.join(", ")
                ),
            ));
        }
        let command_name = current_at[0]
            .as_ref()
            .map(|(_, m)| m.clone())
            .unwrap_or_default();
        if let Some((key, other)) = current_at
            .iter()
            .flatten()
            .find(|(_, m)| *m != command_name)
        {
            return Err(err(
                format!("map.\"{key}\""),
                format!("the four currents come in one command message: `{command_name}`, not `{other}` as well"),
            ));
        }
        let command = messages
            .iter()
            .position(|m| m.codec.name == command_name)
            .unwrap_or(0);
        let answers = match &config.answers {
            None => None,
            Some(a) => {
                let i = messages
                    .iter()
                    .position(|m| &m.codec.name == a)
                    .ok_or_else(|| {
                        err(
                            "answers",
                            format!(
                                "{}: no message `{a}` that the bench sends to `{ecu}`",
                                dbc.display()
                            ),
                        )
                    })?;
                if messages[i].sender != Sender::Bench {
                    return Err(err(
                        "answers",
                        format!("`{a}` is sent by the ECU; name a message it receives"),
                    ));
                }
                if messages[i].period_ns != messages[command].period_ns {
                    return Err(err(
                        "answers",
                        format!(
                            "`{a}` goes out every {} ms and the command `{command_name}` every {} ms: a command answering each `{a}` has its period",
                            messages[i].period_ns as f64 / 1e6,
                            messages[command].period_ns as f64 / 1e6
                        ),
                    ));
                }
                Some(i)
            }
        };
        Ok(BusPlan {
            dbc: config.dbc.clone(),
            ecu: ecu.to_string(),
            messages,
            command,
            answers,
            timeout_periods: config.timeout_periods,
            warnings,
        })
    }

    /// The index of message `name`, if the plan has it.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.messages.iter().position(|m| m.codec.name == name)
    }

    /// The residual signals, (message, signal) in plan order: the bench's
    /// signals that no plant quantity gives and no protection writes, what
    /// `[can.signals]`, `[[can.set]]` and XCP set.
    pub fn residuals(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for (i, m) in self.messages.iter().enumerate() {
            if m.sender != Sender::Bench {
                continue;
            }
            for (k, s) in m.sources.iter().enumerate() {
                if matches!(s, Source::Set(_) | Source::Start(_)) {
                    out.push((i, k));
                }
            }
        }
        out
    }

    /// The command's period (ns): the ECU's control period.
    pub fn command_period_ns(&self) -> u64 {
        self.messages[self.command].period_ns
    }

    /// The share of the bus's capacity each message takes, in plan order.
    pub fn loads(&self, bitrate: f64, data_bitrate: f64) -> Vec<f64> {
        self.messages
            .iter()
            .map(|m| {
                let fd = m.codec.size > 8;
                let (nominal, data) = frame_bits(m.codec.size, fd);
                let t = nominal / bitrate + if fd { data / data_bitrate } else { 0.0 };
                t / (m.period_ns as f64 * 1e-9)
            })
            .collect()
    }

    /// The plan as a person reads it: `skyloop bus`.
    pub fn describe(&self, bitrate: f64, data_bitrate: f64) -> String {
        use std::fmt::Write as _;
        let loads = self.loads(bitrate, data_bitrate);
        let mut out = String::new();
        let _ = writeln!(
            out,
            "bus of {} (ECU node {}), {:.0} kbit/s: load {:.1} %",
            self.dbc.display(),
            self.ecu,
            bitrate / 1e3,
            loads.iter().sum::<f64>() * 100.0
        );
        let _ = writeln!(
            out,
            "  {:<20} {:>6} {:<7} {:>9} {:>6}  {:<9} signals",
            "message", "id", "sender", "period", "load", "e2e"
        );
        for (k, m) in self.messages.iter().enumerate() {
            let role = if k == self.command {
                " (command)"
            } else if Some(k) == self.answers {
                " (answered)"
            } else {
                ""
            };
            let _ = writeln!(
                out,
                "  {:<20} {:>#6x} {:<7} {:>6} ms {:>5.1}%  {:<9} {}{role}",
                m.codec.name,
                m.codec.id,
                match m.sender {
                    Sender::Bench => "bench",
                    Sender::Ecu => "ECU",
                },
                trim(m.period_ns as f64 / 1e6, 3),
                loads[k] * 100.0,
                m.e2e.name(),
                m.sources.len(),
            );
            for (s, src) in m.codec.signals.iter().zip(&m.sources) {
                let what = match *src {
                    Source::Plant {
                        quantity,
                        si_per_unit,
                    } => format!(
                        "<- {}{}",
                        SIGNALS[quantity].0,
                        scale_note(si_per_unit, &s.unit)
                    ),
                    Source::Set(v) => format!("= {v} {} (schedule)", s.unit),
                    Source::Start(v) => {
                        format!("= {v} {} (DBC start value; nothing sets it)", s.unit)
                    }
                    Source::Counter => "E2E counter".into(),
                    Source::Crc => "E2E CRC".into(),
                    Source::Current {
                        corner,
                        si_per_unit,
                    } => {
                        format!(
                            "-> {}{}",
                            CURRENTS[corner],
                            scale_note(si_per_unit, &s.unit)
                        )
                    }
                    Source::Failsafe => format!("-> {FAILSAFE}"),
                    Source::Observed => "recorded".into(),
                    Source::Link(f) => format!("skyloop's link: {f:?}").to_lowercase(),
                };
                let _ = writeln!(out, "      {:<24} {what}", s.name);
            }
        }
        match self.answers {
            Some(a) => {
                let _ = writeln!(
                    out,
                    "the ECU answers {} with {}: lockstep waits for each answer",
                    self.messages[a].codec.name, self.messages[self.command].codec.name
                );
            }
            None if self
                .messages
                .iter()
                .any(|m| m.sources.iter().any(|s| matches!(s, Source::Link(_)))) =>
            {
                let _ = writeln!(
                    out,
                    "skyloop's own controller: each command names the frame it answers"
                );
            }
            None => {
                let _ = writeln!(
                    out,
                    "the ECU is time-triggered (no `answers`): real time only"
                );
            }
        }
        for w in &self.warnings {
            let _ = writeln!(out, "warning: {w}");
        }
        out
    }
}

/// `v` with at most `decimals` decimals, no trailing zeros.
fn trim(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn scale_note(si_per_unit: f64, unit: &str) -> String {
    if si_per_unit == 1.0 {
        String::new()
    } else {
        format!(" (in {unit}, x{})", trim(1.0 / si_per_unit, 6))
    }
}

/// skyloop's own link (`io/dbc/skyloop.dbc`, its node `ECU` the controller)
/// as a bus plan, for `skyloop bus`: classic or CAN FD, the command every
/// `command_period_ms`.
pub fn skyloop_config(fd: bool, command_period_ms: f64) -> BusConfig {
    let channel_signals = super::protocol::CHANNEL_SIGNALS;
    let mut c = BusConfig {
        dbc: "io/dbc/skyloop.dbc".into(),
        ecu: "ECU".into(),
        timeout_periods: DEFAULT_TIMEOUT_PERIODS,
        ..BusConfig::default()
    };
    let skyloop = |counter: String, crc: String| E2eConfig::Skyloop { counter, crc };
    let (command, p) = if fd {
        ("SKY_DamperCmdFD", "Fd")
    } else {
        ("SKY_DamperCmd", "")
    };
    if fd {
        for (k, name) in channel_signals.iter().enumerate() {
            c.map.insert(
                format!("SKY_SensorFD.Fd{name}"),
                Channel::ALL[k].name().into(),
            );
        }
        c.e2e.insert(
            "SKY_SensorFD".into(),
            skyloop("FdSensorCounter".into(), "FdSensorCrc".into()),
        );
        c.link_fields.extend([
            ("SKY_SensorFD.FdValid".to_string(), LinkField::Valid),
            ("SKY_SensorFD.FdCycle".to_string(), LinkField::Cycle),
        ]);
        for f in ["Fl", "Fr", "Rl", "Rr"] {
            c.link_fields
                .push((format!("{command}.FdForce{f}"), LinkField::Unused));
        }
    } else {
        for (k, name) in channel_signals.iter().enumerate() {
            c.map.insert(
                format!("SKY_Sensor{}.{name}", k / 3 + 1),
                Channel::ALL[k].name().into(),
            );
        }
        for n in 1..=5 {
            let m = format!("SKY_Sensor{n}");
            c.e2e.insert(
                m.clone(),
                skyloop(format!("Sensor{n}Counter"), format!("Sensor{n}Crc")),
            );
            c.link_fields
                .push((format!("{m}.Sensor{n}Valid"), LinkField::Valid));
        }
        c.link_fields
            .push(("SKY_Sensor5.Cycle".into(), LinkField::Cycle));
    }
    for (k, corner) in ["Fl", "Fr", "Rl", "Rr"].iter().enumerate() {
        c.map
            .insert(format!("{command}.{p}Current{corner}"), CURRENTS[k].into());
    }
    c.map
        .insert(format!("{command}.{p}CmdFailsafe"), FAILSAFE.into());
    c.link_fields
        .push((format!("{command}.{p}CmdAnswers"), LinkField::Answers));
    c.e2e.insert(
        command.into(),
        skyloop(format!("{p}CmdCounter"), format!("{p}CmdCrc")),
    );
    c.period_ms.insert(command.into(), command_period_ms);
    c.skip = if fd {
        (1..=5)
            .map(|n| format!("SKY_Sensor{n}"))
            .chain(["SKY_DamperCmd".to_string()])
            .collect()
    } else {
        vec!["SKY_SensorFD".into(), "SKY_DamperCmdFD".into()]
    };
    c
}

/// The message's period: the schedule's, else the DBC's `GenMsgCycleTime`.
fn period_of(
    dbc: &Path,
    m: &MessageCodec,
    config: &BusConfig,
) -> Result<(u64, &'static str), PlanError> {
    let (ms, from, key) = match config.period_ms.get(&m.name) {
        Some(&ms) => (ms, "schedule", format!("period_ms.{}", m.name)),
        None => match m.cycle_time_ms.filter(|&t| t > 0.0) {
            Some(ms) => (ms, "DBC", format!("period_ms.{}", m.name)),
            None => {
                return Err(err(
                    format!("period_ms.{}", m.name),
                    format!(
                        "{}: message `{}` has no period: give it a GenMsgCycleTime in the DBC or set [can.period_ms] {} = MS",
                        at(dbc, m.line),
                        m.name,
                        m.name
                    ),
                ))
            }
        },
    };
    let ns = ms * 1e6;
    if !(1.0..=10_000.0).contains(&ms) || (ns / STEP_NS as f64).fract() != 0.0 {
        return Err(err(
            key,
            format!(
                "{} ms ({from}) for `{}`: a period is a whole number of 1 ms plant steps, 1 to 10000",
                ms, m.name
            ),
        ));
    }
    Ok((ns as u64, from))
}

/// The protection `e2e` names, on the counter and CRC signals found, checked
/// against the message's layout.
fn protection_of(
    e2e: &E2eConfig,
    signals: Option<(usize, usize)>,
    m: &MessageCodec,
) -> Result<Protection, PlanError> {
    let key = format!("e2e.{}", m.name);
    let Some((counter, crc)) = signals else {
        return Ok(Protection::None);
    };
    let p = match e2e {
        E2eConfig::None => Protection::None,
        E2eConfig::Skyloop { .. } => Protection::Skyloop { counter, crc },
        E2eConfig::Profile1 {
            data_id,
            data_id_mode,
            ..
        } => Protection::Profile1 {
            counter,
            crc,
            data_id: *data_id,
            mode: match data_id_mode {
                DataIdMode::Both => protection::DataIdMode::Both,
                DataIdMode::Low => protection::DataIdMode::Low,
                DataIdMode::Alternating => protection::DataIdMode::Alternating,
            },
        },
        E2eConfig::Profile2 { data_ids, .. } => Protection::Profile2 {
            counter,
            crc,
            data_ids: data_ids.as_slice().try_into().map_err(|_| {
                err(
                    format!("{key}.data_ids"),
                    format!(
                        "Profile 2 takes 16 data IDs, one per counter value; got {}",
                        data_ids.len()
                    ),
                )
            })?,
        },
        E2eConfig::Custom {
            poly,
            init,
            xorout,
            reflect,
            over_id,
            ..
        } => Protection::Custom {
            counter,
            crc,
            params: CrcParams {
                poly: *poly,
                init: *init,
                refin: *reflect,
                refout: *reflect,
                xorout: *xorout,
            },
            over_id: *over_id,
        },
    };
    p.validate(m).map_err(|e| err(key, e.to_string()))?;
    Ok(p)
}

/// SI units in one of the signal's units, or why the two cannot meet.
fn unit_factor(
    dbc: &Path,
    m: &MessageCodec,
    s: &SignalCodec,
    key: &str,
    quantity: &str,
) -> Result<f64, PlanError> {
    let want = if quantity == FAILSAFE {
        Dimension::None
    } else {
        quantity_dimension(quantity)
    };
    let (dim, factor) = dbc_unit(&s.unit).ok_or_else(|| {
        err(
            format!("map.\"{key}\""),
            format!(
                "{}: signal `{}.{}` has the unit \"{}\", which skyloop does not know; it cannot be converted from `{quantity}` ({})",
                at(dbc, s.line),
                m.name,
                s.name,
                s.unit,
                want.si()
            ),
        )
    })?;
    if dim != want {
        return Err(err(
            format!("map.\"{key}\""),
            format!(
                "{}: signal `{}.{}` is in \"{}\" and `{quantity}` in {}: they measure different things",
                at(dbc, s.line),
                m.name,
                s.name,
                s.unit,
                want.si()
            ),
        ));
    }
    Ok(factor)
}

/// Signals of one message share no bit.
fn check_overlap(dbc: &Path, m: &MessageCodec) -> Result<(), PlanError> {
    let mut owner: [Option<usize>; 512] = [None; 512];
    for (i, s) in m.signals.iter().enumerate() {
        for b in s.bit_positions() {
            let slot = &mut owner[b as usize];
            if let Some(j) = *slot {
                return Err(err(
                    "dbc",
                    format!(
                        "{}: signals `{}` and `{}` of message `{}` share bit {b}",
                        at(dbc, s.line),
                        m.signals[j].name,
                        s.name,
                        m.name
                    ),
                ));
            }
            *slot = Some(i);
        }
    }
    Ok(())
}

/// The plant signal a signal's name and unit suggest.
fn guess_quantity(name: &str, dim: Dimension) -> Option<usize> {
    let n = name.to_ascii_lowercase();
    let corner = corner_of(name);
    let named = |q: &str| plant_quantity(q);
    let with_corner = |base: &str, unit: &str| {
        corner.and_then(|c| named(&format!("{base}_{}_{unit}", ["fl", "fr", "rl", "rr"][c])))
    };
    match dim {
        Dimension::Acceleration if n.contains("lat") => named("lateral_accel_mps2"),
        Dimension::Acceleration => with_corner("accel", "mps2"),
        Dimension::AngularRate if n.contains("roll") => named("roll_rate_radps"),
        Dimension::AngularRate if n.contains("pitch") => named("pitch_rate_radps"),
        Dimension::AngularRate if n.contains("yaw") => named("yaw_rate_radps"),
        Dimension::Length => with_corner("deflection", "m"),
        Dimension::Speed => named("speed_mps"),
        Dimension::Angle if n.contains("steer") => named("steer_angle_rad"),
        Dimension::Angle if n.contains("roll") => named("roll_rad"),
        Dimension::Angle if n.contains("pitch") => named("pitch_rad"),
        Dimension::AngularAcceleration if n.contains("roll") => named("roll_accel_radps2"),
        Dimension::AngularAcceleration if n.contains("pitch") => named("pitch_accel_radps2"),
        Dimension::Force if n.contains("damp") => with_corner("damper_force", "n"),
        Dimension::Force if n.contains("tyre") || n.contains("tire") || n.contains("wheel") => {
            with_corner("tyre_force", "n")
        }
        _ => None,
    }
}

/// The corner a signal's name ends in or has as a word (`I_FL`, `AccelFr`,
/// `rl_height`), fl, fr, rl, rr.
fn corner_of(name: &str) -> Option<usize> {
    const CORNERS: [&str; 4] = ["fl", "fr", "rl", "rr"];
    let n = name.to_ascii_lowercase();
    n.split(|c: char| !c.is_ascii_alphanumeric())
        .find_map(|w| CORNERS.iter().position(|c| w == *c))
        .or_else(|| CORNERS.iter().position(|c| n.ends_with(c)))
}

/// Whether a signal's name says it is an alive counter or a checksum.
fn guess_e2e(name: &str) -> Option<&'static str> {
    let n = name.to_ascii_lowercase();
    if n.contains("crc") || n.contains("checksum") || n.contains("chks") {
        Some("crc")
    } else if n.contains("counter") || n.contains("alive") || n.ends_with("cnt") {
        Some("counter")
    } else {
        None
    }
}

/// The `[can]` part of a schedule for a new ECU, `skyloop bus --draft`: every
/// signal it receives and sends, mapped where the signal's unit and name
/// suggest a plant quantity, set to its start value otherwise, each line
/// saying which.
pub fn draft(db: &Database, dbc: &Path, ecu: &str) -> Result<String, PlanError> {
    use std::fmt::Write as _;
    let mut map = String::new();
    let mut signals = String::new();
    let mut e2e = String::new();
    let mut periods = String::new();
    let mut any = false;
    for m in &db.messages {
        let sent = m.transmitter.as_deref() == Some(ecu);
        let received = !sent
            && m.signals
                .iter()
                .any(|s| s.receivers.iter().any(|r| r == ecu));
        if !sent && !received {
            continue;
        }
        any = true;
        if m.cycle_time_ms.filter(|&t| t > 0.0).is_none() {
            let _ = writeln!(
                periods,
                "{} = 10 # TODO: the DBC gives no GenMsgCycleTime ({})",
                m.name,
                at(dbc, m.line)
            );
        }
        let (mut counter, mut crc) = (None, None);
        for s in &m.signals {
            let key = format!("\"{}.{}\"", m.name, s.name);
            match guess_e2e(&s.name) {
                Some("crc") => {
                    crc = Some(s.name.clone());
                    continue;
                }
                Some(_) => {
                    counter = Some(s.name.clone());
                    continue;
                }
                None => {}
            }
            let unit = dbc_unit(&s.unit);
            if sent {
                let n = s.name.to_ascii_lowercase();
                let corner = corner_of(&s.name);
                match (unit, corner) {
                    (Some((Dimension::Current, _)), Some(c)) => {
                        let _ = writeln!(
                            map,
                            "{key} = \"{}\" # guessed from the unit \"{}\" and the name",
                            CURRENTS[c], s.unit
                        );
                    }
                    _ if n.contains("fail") => {
                        let _ = writeln!(map, "{key} = \"{FAILSAFE}\" # guessed from the name");
                    }
                    _ => {
                        let _ = writeln!(map, "# {key}: sent by the ECU, received and recorded");
                    }
                }
                continue;
            }
            match unit.and_then(|(d, _)| guess_quantity(&s.name, d)) {
                Some(c) => {
                    let _ = writeln!(
                        map,
                        "{key} = \"{}\" # guessed from the unit \"{}\" and the name",
                        SIGNALS[c].0, s.unit
                    );
                }
                None => {
                    let start = s.start_raw.unwrap_or(0.0) * s.factor + s.offset;
                    let _ = writeln!(
                        signals,
                        "{key} = {start} # the DBC's start value; no plant quantity fits \"{}\" [{}, {}]{}",
                        s.name,
                        s.min,
                        s.max,
                        if s.unit.is_empty() { String::new() } else { format!(" {}", s.unit) }
                    );
                }
            }
        }
        match (counter, crc) {
            (Some(c), Some(r)) => {
                let _ = writeln!(
                    e2e,
                    "[can.e2e.{}] # TODO: the profile and data ID from the ECU's specification\nprofile = \"profile1\"\ncounter = \"{c}\"\ncrc = \"{r}\"\ndata_id = {:#x}\n",
                    m.name, m.id
                );
            }
            (c, r) => {
                if let Some(n) = c.or(r) {
                    let _ = writeln!(
                        e2e,
                        "# {}: `{n}` looks like E2E, but a counter and a CRC were not both found\n",
                        m.name
                    );
                }
            }
        }
    }
    if !any {
        return Err(err(
            "ecu",
            format!(
                "{}: no message is sent or received by node `{ecu}`",
                dbc.display()
            ),
        ));
    }
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# The bus of {ecu}, drafted from {}. Check every guess.\n[controller]\nlaw = \"external\"\n\n[can]\ndbc = \"{}\"\necu = \"{ecu}\"\n# answers = \"MESSAGE\" # for a frame-triggered ECU: the message its command answers (lockstep)\n",
        dbc.display(),
        dbc.display()
    );
    let _ = writeln!(out, "[can.map]\n{map}");
    let _ = writeln!(out, "[can.signals]\n{signals}");
    if !periods.is_empty() {
        let _ = writeln!(out, "[can.period_ms]\n{periods}");
    }
    out.push_str(&e2e);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DBC: &str = r#"VERSION ""
NS_ :
BS_:
BU_: BENCH DUT
BO_ 288 Acc: 8 BENCH
 SG_ AccFl : 0|12@1- (0.02,0) [-40.96|40.94] "m/s^2" DUT
 SG_ Odd : 12|4@1+ (1,0) [0|15] "furlongs" DUT
 SG_ Speed : 16|16@1+ (0.01,0) [0|655.35] "km/h" DUT
BO_ 289 NoPeriod: 8 BENCH
 SG_ Flag : 0|1@1+ (1,0) [0|1] "" DUT
BO_ 512 Cmd: 8 DUT
 SG_ IFl : 0|12@1+ (1,0) [0|2500] "mA" BENCH
 SG_ IFr : 12|12@1+ (1,0) [0|2500] "mA" BENCH
 SG_ IRl : 24|12@1+ (1,0) [0|2500] "mA" BENCH
 SG_ IRr : 36|12@1+ (1,0) [0|2500] "mA" BENCH
BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_DEF_DEF_ "GenMsgCycleTime" 0;
BA_ "GenMsgCycleTime" BO_ 288 10;
BA_ "GenMsgCycleTime" BO_ 512 10;
"#;

    fn config(extra: &[(&str, &str)]) -> BusConfig {
        let mut map: BTreeMap<String, String> = [
            ("Cmd.IFl", "current_fl_a"),
            ("Cmd.IFr", "current_fr_a"),
            ("Cmd.IRl", "current_rl_a"),
            ("Cmd.IRr", "current_rr_a"),
        ]
        .iter()
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .collect();
        for (a, b) in extra {
            map.insert(a.to_string(), b.to_string());
        }
        BusConfig {
            dbc: "ecu.dbc".into(),
            ecu: "DUT".into(),
            map,
            period_ms: BTreeMap::from([("NoPeriod".to_string(), 100.0)]),
            timeout_periods: 2.5,
            ..BusConfig::default()
        }
    }

    fn resolve(c: &BusConfig) -> Result<BusPlan, PlanError> {
        let db = Database::parse(Path::new("ecu.dbc"), DBC).unwrap();
        BusPlan::resolve_in(&db, c)
    }

    #[test]
    fn a_good_mapping_resolves_with_units_periods_and_warnings() {
        let p = resolve(&config(&[
            ("Acc.Speed", "speed_mps"),
            ("Acc.AccFl", "accel_fl_mps2"),
        ]))
        .unwrap();
        let acc = &p.messages[0];
        assert_eq!(acc.period_ns, 10_000_000);
        assert_eq!(acc.period_from, "DBC");
        assert!(
            matches!(acc.sources[2], Source::Plant { quantity: 12, si_per_unit } if (si_per_unit - 1.0 / 3.6).abs() < 1e-15)
        );
        assert_eq!(p.messages[p.command].codec.name, "Cmd");
        assert_eq!(p.command_period_ns(), 10_000_000);
        // Odd and Flag are received and set by nothing.
        assert_eq!(p.warnings.len(), 2, "{:?}", p.warnings);
        assert!(p.warnings[0].contains("Acc.Odd"), "{}", p.warnings[0]);
        assert!(p
            .describe(500_000.0, 2e6)
            .contains("speed_mps (in km/h, x3.6)"));
    }

    #[test]
    fn skyloops_own_dbc_is_one_such_bus() {
        let db = Database::parse(Path::new("skyloop.dbc"), crate::can::SKYLOOP_DBC).unwrap();
        for fd in [false, true] {
            let p = BusPlan::resolve_in(&db, &skyloop_config(fd, 2.0)).unwrap();
            assert!(p.warnings.is_empty(), "{:?}", p.warnings);
            assert_eq!(p.messages.len(), if fd { 2 } else { 6 });
            assert_eq!(p.command_period_ns(), 2_000_000);
            let mapped = p
                .messages
                .iter()
                .flat_map(|m| &m.sources)
                .filter(|s| matches!(s, Source::Plant { .. }))
                .count();
            assert_eq!(mapped, 14, "every sensor channel");
        }
    }

    #[test]
    fn each_mistake_is_named_by_its_key_and_dbc_line() {
        let e = resolve(&config(&[("Acc.Odd", "accel_fl_mps2")])).unwrap_err();
        assert_eq!(e.key, "map.\"Acc.Odd\"");
        assert!(
            e.problem.contains("ecu.dbc:7") && e.problem.contains("furlongs"),
            "{}",
            e.problem
        );
        let e = resolve(&config(&[("Acc.Nothing", "accel_fl_mps2")])).unwrap_err();
        assert_eq!(e.key, "map.\"Acc.Nothing\"");
        assert!(
            e.problem.contains("ecu.dbc:5") && e.problem.contains("no signal `Nothing`"),
            "{}",
            e.problem
        );
        let e = resolve(&config(&[("Acc.Speed", "accel_fl_mps2")])).unwrap_err();
        assert!(
            e.problem.contains("measure different things"),
            "{}",
            e.problem
        );
        let e = resolve(&config(&[("Acc.Speed", "current_fl_a")])).unwrap_err();
        assert!(e.problem.contains("no plant quantity"), "{}", e.problem);
        // Two signals onto one current.
        let e = resolve(&config(&[("Cmd.IRr", "current_fl_a")])).unwrap_err();
        assert!(e.problem.contains("already"), "{}", e.problem);
        // A message without a period.
        let mut c = config(&[]);
        c.period_ms.clear();
        let e = resolve(&c).unwrap_err();
        assert_eq!(e.key, "period_ms.NoPeriod");
        assert!(
            e.problem.contains("ecu.dbc:9") && e.problem.contains("no period"),
            "{}",
            e.problem
        );
        // A signal both mapped and set.
        let mut c = config(&[("Acc.Speed", "speed_mps")]);
        c.signals.insert("Acc.Speed".into(), 50.0);
        let e = resolve(&c).unwrap_err();
        assert_eq!(e.key, "signals.\"Acc.Speed\"");
        // A set value out of range.
        let mut c = config(&[]);
        c.signals.insert("NoPeriod.Flag".into(), 2.0);
        let e = resolve(&c).unwrap_err();
        assert!(
            e.problem.contains("outside the signal's range"),
            "{}",
            e.problem
        );
        // A node that is not in the DBC.
        let mut c = config(&[]);
        c.ecu = "ABS".into();
        assert_eq!(resolve(&c).unwrap_err().key, "ecu");
        // The answered message must have the command's period.
        let mut c = config(&[]);
        c.answers = Some("NoPeriod".into());
        assert!(resolve(&c).unwrap_err().problem.contains("every 100 ms"));
    }

    #[test]
    fn the_residual_signals_are_the_bench_signals_nothing_maps() {
        let p = resolve(&config(&[("Acc.Speed", "speed_mps")])).unwrap();
        let names: Vec<String> = p
            .residuals()
            .iter()
            .map(|&(i, k)| {
                format!(
                    "{}.{}",
                    p.messages[i].codec.name, p.messages[i].codec.signals[k].name
                )
            })
            .collect();
        // AccFl is left unmapped here too; Speed is the plant's; the command's are the ECU's.
        assert_eq!(names, ["Acc.AccFl", "Acc.Odd", "NoPeriod.Flag"]);
    }

    #[test]
    fn any_plant_signal_maps_in_its_unit_and_a_wrong_one_is_named() {
        // A state quantity beyond the sensor channels, in km/h from m/s.
        let p = resolve(&config(&[("Acc.Speed", "heave_rate_mps")])).unwrap();
        let q = skyloop_core::signals::signal("heave_rate_mps").unwrap();
        assert!(q >= CHANNELS);
        assert!(
            matches!(p.messages[0].sources[2], Source::Plant { quantity, si_per_unit } if quantity == q && (si_per_unit - 1.0 / 3.6).abs() < 1e-15)
        );
        assert!(needs_plant_state(&p));
        assert!(p.describe(500_000.0, 2e6).contains("<- heave_rate_mps"));
        // A force onto a speed signal: both named.
        let e = resolve(&config(&[("Acc.Speed", "tyre_force_fl_n")])).unwrap_err();
        assert!(
            e.problem.contains("km/h")
                && e.problem.contains("tyre_force_fl_n")
                && e.problem.contains("N: they measure different things"),
            "{}",
            e.problem
        );
        // Only the sensor channels: the sensor frame is enough.
        let p = resolve(&config(&[("Acc.Speed", "speed_mps")])).unwrap();
        assert!(!needs_plant_state(&p));
    }

    #[test]
    fn a_corner_is_a_word_or_the_end_of_a_name() {
        assert_eq!(corner_of("Defl_FR"), Some(1));
        assert_eq!(corner_of("AccelRl"), Some(2));
        assert_eq!(corner_of("rr_height"), Some(3));
        assert_eq!(corner_of("DeflFl"), Some(0));
        assert_eq!(corner_of("Speed"), None);
    }

    #[test]
    fn a_draft_maps_what_the_units_and_names_suggest() {
        let db = Database::parse(Path::new("ecu.dbc"), DBC).unwrap();
        let d = draft(&db, Path::new("ecu.dbc"), "DUT").unwrap();
        assert!(d.contains("\"Acc.AccFl\" = \"accel_fl_mps2\""), "{d}");
        assert!(d.contains("\"Acc.Speed\" = \"speed_mps\""), "{d}");
        assert!(d.contains("\"Cmd.IFl\" = \"current_fl_a\""), "{d}");
        assert!(d.contains("\"NoPeriod.Flag\" = 0"), "{d}");
        assert!(d.contains("NoPeriod = 10 # TODO"), "{d}");
        // The draft is TOML.
        let _: toml::Table = toml::from_str(&d).unwrap();
    }
}

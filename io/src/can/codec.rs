//! Signal packing as the DBC file defines it: each signal's start bit, length,
//! byte order (Intel or Motorola), sign, factor and offset, read from
//! `io/dbc/skyloop.dbc` by can-dbc at start. Values outside a signal's
//! `[min|max]`, or beyond what its bits hold, are refused before sending.

use std::path::Path;

use can_dbc::{AttributeValue, ByteOrder, Dbc, MessageId, NumericValue, ValueType};

/// One signal, resolved for packing.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalCodec {
    /// Its name in the DBC.
    pub name: String,
    start_bit: u32,
    size: u32,
    motorola: bool,
    signed: bool,
    /// Physical = raw * factor + offset.
    pub factor: f64,
    /// Physical = raw * factor + offset.
    pub offset: f64,
    /// Smallest physical value accepted.
    pub min: f64,
    /// Largest physical value accepted.
    pub max: f64,
    /// Its unit, as the DBC writes it.
    pub unit: String,
    /// The nodes that receive it.
    pub receivers: Vec<String>,
    /// `GenSigStartValue` (raw), the signal's own or the DBC's default.
    pub start_raw: Option<f64>,
    /// Its line in the DBC file (1-based), where it could be found.
    pub line: Option<usize>,
}

/// One message, resolved for packing.
#[derive(Debug, Clone, PartialEq)]
pub struct MessageCodec {
    /// Its name in the DBC.
    pub name: String,
    /// 11-bit (standard) CAN id.
    pub id: u16,
    /// Payload length (bytes).
    pub size: usize,
    /// Its signals in DBC order.
    pub signals: Vec<SignalCodec>,
    /// The node that sends it (none for `Vector__XXX`).
    pub transmitter: Option<String>,
    /// `GenMsgCycleTime` (ms), the message's own or the DBC's default (0: none).
    pub cycle_time_ms: Option<f64>,
    /// Its line in the DBC file (1-based), where it could be found.
    pub line: Option<usize>,
}

/// A signal value the DBC does not allow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutOfRange {
    /// Index of the signal in its message.
    pub signal: usize,
    /// The value refused.
    pub value: f64,
}

/// A DBC file that cannot serve skyloop.
#[derive(Debug, thiserror::Error)]
pub enum DbcError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The OS's reason.
        source: std::io::Error,
    },
    /// The parser did not accept it.
    #[error("{}: not a DBC file this parser reads: {detail}", path.display())]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// The parser's words.
        detail: String,
    },
    /// A message has a 29-bit id.
    #[error("{}: message {message}: skyloop uses 11-bit ids", path.display())]
    ExtendedId {
        /// The file.
        path: std::path::PathBuf,
        /// The message.
        message: String,
    },
    /// A signal does not fit its message.
    #[error("{}: message {message} signal {signal}: does not fit the {size}-byte payload", path.display())]
    SignalDoesNotFit {
        /// The file.
        path: std::path::PathBuf,
        /// The message.
        message: String,
        /// The signal.
        signal: String,
        /// The payload size (bytes).
        size: usize,
    },
    /// A message skyloop needs is missing.
    #[error("the DBC has no message {0}")]
    NoMessage(String),
    /// skyloop's link does not resolve as a bus plan of the DBC.
    #[error("skyloop's link in the DBC: {0}")]
    Plan(String),
    /// A signal skyloop needs is missing.
    #[error("message {message} has no signal {signal}")]
    NoSignal {
        /// The message.
        message: String,
        /// The signal.
        signal: String,
    },
}

fn number(v: &NumericValue) -> f64 {
    match *v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

fn attribute_number(v: &AttributeValue) -> Option<f64> {
    match *v {
        AttributeValue::Uint(u) => Some(u as f64),
        AttributeValue::Int(i) => Some(i as f64),
        AttributeValue::Double(d) => Some(d),
        AttributeValue::String(ref s) => s.trim().parse().ok(),
    }
}

/// The two attributes a bus needs: each message's period and each signal's start value.
struct Attributes<'a> {
    dbc: &'a Dbc,
}

impl<'a> Attributes<'a> {
    fn of(dbc: &'a Dbc) -> Self {
        Attributes { dbc }
    }

    fn default(&self, name: &str) -> Option<f64> {
        self.dbc
            .attribute_defaults
            .iter()
            .find(|d| d.name == name)
            .and_then(|d| attribute_number(&d.value))
    }

    fn cycle_time(&self, id: MessageId) -> Option<f64> {
        self.dbc
            .attribute_values_message
            .iter()
            .find(|a| a.name == "GenMsgCycleTime" && a.message_id == id)
            .and_then(|a| attribute_number(&a.value))
            .or_else(|| self.default("GenMsgCycleTime"))
    }

    fn start_value(&self, id: MessageId, signal: &str) -> Option<f64> {
        self.dbc
            .attribute_values_signal
            .iter()
            .find(|a| a.name == "GenSigStartValue" && a.message_id == id && a.signal_name == signal)
            .and_then(|a| attribute_number(&a.value))
            .or_else(|| self.default("GenSigStartValue"))
    }
}

/// The line (1-based) of `BO_ <id> <message>:`.
fn message_line(text: &str, message: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            let mut w = l.split_whitespace();
            w.next() == Some("BO_") && w.nth(1).is_some_and(|n| n.trim_end_matches(':') == message)
        })
        .map(|i| i + 1)
}

/// The line (1-based) of signal `signal` in message `message`.
fn signal_line(text: &str, message: &str, signal: &str) -> Option<usize> {
    let start = message_line(text, message)?;
    text.lines()
        .enumerate()
        .skip(start)
        .take_while(|(_, l)| !l.trim_start().starts_with("BO_"))
        .find(|(_, l)| {
            let mut w = l.split_whitespace();
            w.next() == Some("SG_") && w.next() == Some(signal)
        })
        .map(|(i, _)| i + 1)
}

/// Every message of a DBC file.
#[derive(Debug, Clone, PartialEq)]
pub struct Database {
    /// Messages in file order.
    pub messages: Vec<MessageCodec>,
}

impl Database {
    /// Parses DBC text that came from `path` (named in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self, DbcError> {
        let dbc = Dbc::try_from(text).map_err(|e| DbcError::Parse {
            path: path.to_path_buf(),
            detail: format!("{e:?}"),
        })?;
        let attrs = Attributes::of(&dbc);
        let mut messages = Vec::new();
        for m in &dbc.messages {
            let MessageId::Standard(id) = m.id else {
                return Err(DbcError::ExtendedId {
                    path: path.to_path_buf(),
                    message: m.name.clone(),
                });
            };
            let size = m.size as usize;
            let mut signals = Vec::new();
            for s in &m.signals {
                let sig = SignalCodec {
                    name: s.name.clone(),
                    start_bit: s.start_bit as u32,
                    size: s.size as u32,
                    motorola: matches!(s.byte_order, ByteOrder::BigEndian),
                    signed: matches!(s.value_type, ValueType::Signed),
                    factor: s.factor,
                    offset: s.offset,
                    min: number(&s.min),
                    max: number(&s.max),
                    unit: s.unit.clone(),
                    receivers: s.receivers.clone(),
                    start_raw: attrs.start_value(m.id, &s.name),
                    line: signal_line(text, &m.name, &s.name),
                };
                if sig.size == 0
                    || sig.size > 64
                    || sig.factor == 0.0
                    || !sig.bits().iter().all(|&b| (b as usize) < size * 8)
                {
                    return Err(DbcError::SignalDoesNotFit {
                        path: path.to_path_buf(),
                        message: m.name.clone(),
                        signal: s.name.clone(),
                        size,
                    });
                }
                signals.push(sig);
            }
            messages.push(MessageCodec {
                name: m.name.clone(),
                id,
                size,
                signals,
                transmitter: m.transmitter.clone(),
                cycle_time_ms: attrs.cycle_time(m.id),
                line: message_line(text, &m.name),
            });
        }
        Ok(Database { messages })
    }

    /// Reads and parses a DBC file.
    pub fn load(path: &Path) -> Result<Self, DbcError> {
        let text = std::fs::read_to_string(path).map_err(|source| DbcError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// The message named `name`.
    pub fn message(&self, name: &str) -> Result<&MessageCodec, DbcError> {
        self.messages
            .iter()
            .find(|m| m.name == name)
            .ok_or_else(|| DbcError::NoMessage(name.to_string()))
    }
}

impl SignalCodec {
    /// The payload bits it occupies (bit b is bit b % 8 of byte b / 8).
    pub fn bit_positions(&self) -> Vec<u32> {
        self.bits()
    }

    /// The payload bit positions of the signal, least significant bit first
    /// (bit b of the payload is bit b % 8 of byte b / 8).
    fn bits(&self) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.size as usize);
        if self.motorola {
            // DBC Motorola: the start bit is the MSB; walk down within a byte, then
            // to bit 7 of the next byte.
            let mut b = self.start_bit;
            let mut msb_first = Vec::with_capacity(self.size as usize);
            for _ in 0..self.size {
                msb_first.push(b);
                b = if b % 8 == 0 { b + 15 } else { b - 1 };
            }
            out.extend(msb_first.into_iter().rev());
        } else {
            out.extend(self.start_bit..self.start_bit + self.size);
        }
        out
    }

    /// Whether `value` is within the signal's `[min|max]`; `[0|0]`, as many
    /// DBC files write it, means no range beyond what the bits hold. NaN never.
    #[inline]
    pub fn admits(&self, value: f64) -> bool {
        if self.min == 0.0 && self.max == 0.0 {
            return value.is_finite();
        }
        value >= self.min && value <= self.max
    }

    /// The physical values it can go out with: its DBC range, within what its
    /// bits hold (the bits' alone where the DBC gives `[0|0]`).
    pub fn range(&self) -> (f64, f64) {
        let (lo, hi) = if self.signed {
            (
                -(2f64.powi(self.size as i32 - 1)),
                2f64.powi(self.size as i32 - 1) - 1.0,
            )
        } else {
            (0.0, 2f64.powi(self.size as i32) - 1.0)
        };
        let (a, b) = (
            lo * self.factor + self.offset,
            hi * self.factor + self.offset,
        );
        let (bits_lo, bits_hi) = (a.min(b), a.max(b));
        if self.min == 0.0 && self.max == 0.0 {
            (bits_lo, bits_hi)
        } else {
            (self.min.max(bits_lo), self.max.min(bits_hi))
        }
    }

    /// Writes `value` into `data`; refuses values outside `[min, max]` or NaN.
    #[inline]
    pub fn encode(&self, data: &mut [u8], value: f64) -> Result<(), f64> {
        if !self.admits(value) {
            return Err(value);
        }
        let raw = ((value - self.offset) / self.factor).round();
        // The DBC's [min|max] may claim more than the bits hold: refuse that too.
        let (lo, hi) = if self.signed {
            (
                -(2f64.powi(self.size as i32 - 1)),
                2f64.powi(self.size as i32 - 1) - 1.0,
            )
        } else {
            (0.0, 2f64.powi(self.size as i32) - 1.0)
        };
        if raw < lo || raw > hi {
            return Err(value);
        }
        let raw = if self.signed {
            raw as i64 as u64
        } else {
            raw as u64
        };
        self.put_raw(data, raw);
        Ok(())
    }

    /// Its length (bits).
    #[inline]
    pub fn width(&self) -> u32 {
        self.size
    }

    /// The payload byte the signal fills exactly, if it is 8 bits on a byte
    /// boundary; its raw value is then that byte, in either byte order.
    #[inline]
    pub fn whole_byte(&self) -> Option<usize> {
        // An Intel byte starts at its bit 0, a Motorola one at its bit 7 (the MSB).
        let edge = if self.motorola { 7 } else { 0 };
        (self.size == 8 && self.start_bit % 8 == edge).then_some((self.start_bit / 8) as usize)
    }

    /// A raw value whose physical value is outside `[min|max]`, for a fault
    /// that sends one: one step beyond the maximum, else below the minimum;
    /// none where the range covers every raw value the bits hold.
    pub fn raw_beyond_range(&self) -> Option<u64> {
        let (lo, hi) = if self.signed {
            (-(1i128 << (self.size - 1)), (1i128 << (self.size - 1)) - 1)
        } else {
            (0, (1i128 << self.size) - 1)
        };
        let (a, b) = (
            ((self.min - self.offset) / self.factor).round() as i128,
            ((self.max - self.offset) / self.factor).round() as i128,
        );
        let (raw_min, raw_max) = (a.min(b), a.max(b));
        let raw = if raw_max < hi {
            raw_max + 1
        } else if raw_min > lo {
            raw_min - 1
        } else {
            return None;
        };
        let mask = if self.size == 64 {
            u64::MAX
        } else {
            (1u64 << self.size) - 1
        };
        Some(raw as i64 as u64 & mask)
    }

    /// Writes a raw (unscaled) value.
    #[inline]
    pub fn put_raw(&self, data: &mut [u8], raw: u64) {
        let mut b = if self.motorola {
            self.motorola_lsb()
        } else {
            self.start_bit
        };
        for i in 0..self.size {
            let bit = (raw >> i) & 1;
            let (byte, shift) = ((b / 8) as usize, b % 8);
            data[byte] = (data[byte] & !(1 << shift)) | ((bit as u8) << shift);
            b = self.next_bit(b);
        }
    }

    /// Reads the raw (unscaled) value.
    #[inline]
    pub fn get_raw(&self, data: &[u8]) -> u64 {
        let mut b = if self.motorola {
            self.motorola_lsb()
        } else {
            self.start_bit
        };
        let mut raw = 0u64;
        for i in 0..self.size {
            raw |= (((data[(b / 8) as usize] >> (b % 8)) & 1) as u64) << i;
            b = self.next_bit(b);
        }
        raw
    }

    /// Reads the physical value.
    #[inline]
    pub fn decode(&self, data: &[u8]) -> f64 {
        let raw = self.get_raw(data);
        let v = if self.signed && self.size < 64 && raw >> (self.size - 1) & 1 == 1 {
            (raw as i64 - (1i64 << self.size)) as f64
        } else if self.signed {
            raw as i64 as f64
        } else {
            raw as f64
        };
        v * self.factor + self.offset
    }

    /// The LSB of a Motorola signal: `size - 1` steps down the sawtooth from the MSB.
    fn motorola_lsb(&self) -> u32 {
        let mut b = self.start_bit;
        for _ in 1..self.size {
            b = if b % 8 == 0 { b + 15 } else { b - 1 };
        }
        b
    }

    /// The next more significant bit after `b`.
    #[inline]
    fn next_bit(&self, b: u32) -> u32 {
        if !self.motorola {
            b + 1
        } else if b % 8 == 7 {
            b.wrapping_sub(15)
        } else {
            b + 1
        }
    }
}

impl MessageCodec {
    /// The index of signal `name`.
    pub fn signal(&self, name: &str) -> Result<usize, DbcError> {
        self.signals
            .iter()
            .position(|s| s.name == name)
            .ok_or_else(|| DbcError::NoSignal {
                message: self.name.clone(),
                signal: name.to_string(),
            })
    }
}

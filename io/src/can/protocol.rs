//! skyloop's frames on the bus, as `io/dbc/skyloop.dbc` defines them.
//!
//! - Classic CAN: the sensor frame in five 8-byte messages `SKY_Sensor1..5`
//!   (three channels each, in `Channel::ALL` order; the fifth also carries the
//!   plant cycle), and the damper command in one, `SKY_DamperCmd`.
//! - CAN FD: one 64-byte message each way, `SKY_SensorFD` and `SKY_DamperCmdFD`.
//!
//! Every message ends in its E2E block (alive counter, CRC). A value outside its
//! signal's range (or NaN) is refused before sending: the channel goes out with
//! its valid bit cleared and the refusal is counted.

use skyloop_core::channel::CHANNELS;

use super::codec::{Database, DbcError, MessageCodec};
use super::e2e::{LinkCounters, Reception, Sequence};
use super::plan::{skyloop_config, BusPlan, LinkField, PlannedMessage, Sender, Source};
use super::protection::Protection;
use super::socket::Received;

/// Frame layout on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// Classic CAN, 8-byte frames.
    #[default]
    Classic,
    /// CAN FD, 64-byte frames.
    Fd,
}

impl Layout {
    /// Whether frames are CAN FD.
    pub fn is_fd(self) -> bool {
        self == Layout::Fd
    }
}

/// The DBC signal names of the channels in `io/dbc/skyloop.dbc`, `Channel::ALL` order.
pub const CHANNEL_SIGNALS: [&str; CHANNELS] = [
    "AccelFl",
    "AccelFr",
    "AccelRl",
    "AccelRr",
    "RollRate",
    "PitchRate",
    "YawRate",
    "DeflectionFl",
    "DeflectionFr",
    "DeflectionRl",
    "DeflectionRr",
    "LateralAccel",
    "Speed",
    "SteerAngle",
];

/// Most messages one sensor frame needs.
pub const MAX_SENSOR_MESSAGES: usize = 5;

#[derive(Debug, Clone)]
struct Part {
    msg: MessageCodec,
    channels: Vec<(usize, usize)>,
    valid: usize,
    counter: usize,
    cycle: Option<usize>,
    protection: Protection,
}

/// skyloop's link in `db` as a bus plan: the one description of its messages
/// that both codecs below are built from, as any ECU's bus is.
fn skyloop_plan(db: &Database, layout: Layout) -> Result<BusPlan, DbcError> {
    BusPlan::resolve_in(db, &skyloop_config(layout == Layout::Fd, 1.0))
        .map_err(|e| DbcError::Plan(format!("{}: {}", e.key, e.problem)))
}

/// The signal of `m` whose source is `want`.
fn signal_of(m: &PlannedMessage, want: Source) -> Result<usize, DbcError> {
    m.sources
        .iter()
        .position(|s| *s == want)
        .ok_or_else(|| DbcError::Plan(format!("message {} has no {want:?} signal", m.codec.name)))
}

/// Encoder and decoder of the sensor frame.
#[derive(Debug, Clone)]
pub struct SensorWire {
    layout: Layout,
    parts: Vec<Part>,
}

/// A sensor frame as the controller rebuilds it from the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFromBus {
    /// Channel values.
    pub values: [f64; CHANNELS],
    /// Valid bits.
    pub valid: u32,
    /// Alive counter (4 bits).
    pub counter: u8,
    /// Plant cycle, whole: classic CAN carries its low 16 bits and CAN FD
    /// its low 32, which the assembly extends past each wrap.
    pub cycle: u64,
    /// All its messages passed E2E in sequence.
    pub link_ok: bool,
    /// Latest kernel receive time of its messages (ns since the epoch).
    pub kernel_rx_ns: Option<u64>,
}

/// Collects the messages of one sensor frame.
#[derive(Debug, Clone, Copy)]
pub struct SensorAssembly {
    values: [f64; CHANNELS],
    valid: u32,
    counter: Option<u8>,
    got: u8,
    ok: bool,
    cycle: u64,
    rx: Option<u64>,
    seq: [Sequence; MAX_SENSOR_MESSAGES],
    last_cycle: Option<u64>,
}

/// The whole cycle of a frame whose field holds the low `bits` bits of it
/// (`wire`), given the last whole cycle assembled: the one nearest to it.
/// Frames come in order, a few may be lost or repeated, so the nearest is
/// right while less than half the field's span passes between two frames.
#[inline]
pub fn whole_cycle(last: Option<u64>, wire: u64, bits: u32) -> u64 {
    let Some(last) = last else { return wire };
    let span = 1u64 << bits;
    let mask = span - 1;
    let candidate = (last & !mask) | (wire & mask);
    if candidate + span / 2 < last {
        candidate + span
    } else if candidate > last + span / 2 && candidate >= span {
        candidate - span
    } else {
        candidate
    }
}

impl Default for SensorAssembly {
    fn default() -> Self {
        SensorAssembly {
            values: [0.0; CHANNELS],
            valid: 0,
            counter: None,
            got: 0,
            ok: true,
            cycle: 0,
            rx: None,
            seq: [Sequence::default(); MAX_SENSOR_MESSAGES],
            last_cycle: None,
        }
    }
}

impl SensorWire {
    /// Resolves the sensor messages of `layout` in `db`, from skyloop's bus plan.
    pub fn new(db: &Database, layout: Layout) -> Result<Self, DbcError> {
        let plan = skyloop_plan(db, layout)?;
        let mut parts = Vec::new();
        for m in plan.messages.iter().filter(|m| m.sender == Sender::Bench) {
            let channels = m
                .sources
                .iter()
                .enumerate()
                .filter_map(|(k, s)| match *s {
                    Source::Plant { quantity, .. } => Some((quantity, k)),
                    _ => None,
                })
                .collect();
            parts.push(Part {
                msg: m.codec.clone(),
                channels,
                valid: signal_of(m, Source::Link(LinkField::Valid))?,
                counter: signal_of(m, Source::Counter)?,
                cycle: signal_of(m, Source::Link(LinkField::Cycle)).ok(),
                protection: m.protection.clone(),
            });
        }
        Ok(SensorWire { layout, parts })
    }

    /// The layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The messages it sends, for bus-load figures.
    pub fn messages(&self) -> impl Iterator<Item = &MessageCodec> {
        self.parts.iter().map(|p| &p.msg)
    }

    /// Encodes one frame into `out`; returns how many messages (and their ids and lengths).
    #[inline]
    pub fn encode(
        &self,
        values: &[f64; CHANNELS],
        valid: u32,
        cycle: u64,
        counters: &mut LinkCounters,
        out: &mut [([u8; 64], u16, usize); MAX_SENSOR_MESSAGES],
    ) -> usize {
        let counter = (cycle & 0x0F) as u8;
        for (k, p) in self.parts.iter().enumerate() {
            let d = &mut out[k].0;
            d.fill(0);
            let mut bits = 0u64;
            for (j, &(c, s)) in p.channels.iter().enumerate() {
                let ok = valid & (1 << c) != 0 && p.msg.signals[s].encode(d, values[c]).is_ok();
                if valid & (1 << c) != 0 && !ok {
                    counters.refused += 1;
                }
                if ok {
                    bits |= 1 << j;
                }
            }
            p.msg.signals[p.valid].put_raw(d, bits);
            if let Some(cs) = p.cycle {
                let width = if self.layout == Layout::Fd {
                    0xFFFF_FFFF
                } else {
                    0xFFFF
                };
                p.msg.signals[cs].put_raw(d, cycle & width);
            }
            p.protection.protect(&p.msg, &mut d[..p.msg.size], counter);
            out[k].1 = p.msg.id;
            out[k].2 = p.msg.size;
        }
        self.parts.len()
    }

    /// Takes one received message; returns a whole frame when its last message arrives.
    #[inline]
    pub fn take(
        &self,
        r: &Received,
        asm: &mut SensorAssembly,
        counters: &mut LinkCounters,
    ) -> Option<SensorFromBus> {
        let k = self.parts.iter().position(|p| p.msg.id == r.id)?;
        let p = &self.parts[k];
        let d = &r.data[..r.len.min(64)];
        if r.len < p.msg.size {
            counters.corrupt += 1;
            asm.ok = false;
            return None;
        }
        let counter = p.msg.signals[p.counter].get_raw(d) as u8;
        let verdict = if !p.protection.check(&p.msg, &d[..p.msg.size]).crc_ok {
            Reception::Corrupt
        } else {
            asm.seq[k].check(counter)
        };
        if verdict == Reception::Repeated {
            // A copy of what was already taken: counted, never used.
            counters.repeated += 1;
            asm.ok = false;
            return None;
        }
        let usable = counters.count(verdict);
        if asm.counter != Some(counter) {
            // A new frame begins; whatever was half collected is lost.
            asm.counter = Some(counter);
            asm.got = 0;
            asm.valid = 0;
            asm.ok = true;
            asm.rx = None;
        }
        asm.ok &= usable;
        if verdict != Reception::Corrupt {
            let bits = p.msg.signals[p.valid].get_raw(d);
            for (j, &(c, s)) in p.channels.iter().enumerate() {
                asm.values[c] = p.msg.signals[s].decode(d);
                if bits & (1 << j) != 0 {
                    asm.valid |= 1 << c;
                }
            }
            if let Some(cs) = p.cycle {
                asm.cycle = p.msg.signals[cs].get_raw(d);
            }
        }
        asm.rx = asm.rx.max(r.kernel_rx_ns);
        asm.got |= 1 << k;
        if asm.got.count_ones() as usize == self.parts.len() {
            asm.got = 0;
            asm.counter = None;
            let bits = if self.layout == Layout::Fd { 32 } else { 16 };
            let cycle = whole_cycle(asm.last_cycle, asm.cycle, bits);
            asm.last_cycle = Some(cycle);
            return Some(SensorFromBus {
                values: asm.values,
                valid: asm.valid,
                counter,
                cycle,
                link_ok: asm.ok,
                kernel_rx_ns: asm.rx,
            });
        }
        None
    }
}

/// A damper command as it crosses the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandOnBus {
    /// Currents (A).
    pub current_cmd_a: [f64; 4],
    /// Controller fail-safe code.
    pub failsafe: u8,
    /// The sensor frame answered: its counter (classic) or its cycle (FD).
    pub answers: u64,
    /// The message passed E2E in sequence.
    pub link_ok: bool,
    /// Its 4-bit alive counter (0 when the CRC failed).
    pub counter: u8,
    /// Kernel receive time (ns since the epoch).
    pub kernel_rx_ns: Option<u64>,
}

/// How many of its latest sensor frames the plant keeps the send time of: a
/// command answering an older one cannot be matched.
pub const ANSWER_WINDOW: u64 = 16;

impl Layout {
    /// Bits of a command's `answers` field: the sensor frame's 4-bit counter on
    /// classic CAN, the low 32 bits of its cycle on CAN FD.
    pub fn answer_bits(self) -> u32 {
        match self {
            Layout::Classic => 4,
            Layout::Fd => 32,
        }
    }
}

/// The sensor cycle a command's `answers` field names, given the last cycle the
/// plant sent (`None` before its first frame): the newest cycle at or before it
/// whose low `bits` bits equal `answers`. `None` when that is no frame the plant
/// sent within its last [`ANSWER_WINDOW`]: before the start, ahead of the plant
/// (a forged or foreign frame), too old, or a value wider than the field.
#[inline]
pub fn answered_cycle(last_sent: Option<u64>, answers: u64, bits: u32) -> Option<u64> {
    let k = last_sent?;
    let mask = if bits >= 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    };
    if answers & !mask != 0 {
        return None;
    }
    let back = k.wrapping_sub(answers) & mask;
    if back >= ANSWER_WINDOW || back > k {
        return None;
    }
    Some(k - back)
}

/// Whether a command's `answers` field still names one frame. Classic CAN's
/// 4-bit field repeats every 16 frames, so [`answered_cycle`] takes the newest
/// frame with those bits. That is right while commands keep coming: the
/// controller answers the newest frame it has. A command that ends a silence
/// of a whole span (16 frames sent, none answered) may answer an older frame
/// with the same bits, one still unanswered, such as a command delayed 120 ms.
/// Its frame, and so its age, cannot be told: the plant refuses it as stale.
/// The next command, coming within 16 frames, is taken again. A controller
/// that answers frames more than 16 old while its commands keep coming cannot
/// be told from one that answers fresh frames: classic CAN needs a controller
/// that answers the newest frame it has, as skyloop's does.
#[derive(Debug, Clone, Copy)]
pub struct AnswerGuard {
    span: u64,
    last_taken: Option<u64>,
    sent_at_last_arrival: Option<u64>,
}

impl AnswerGuard {
    /// A guard for an `answers` field of `bits` bits.
    pub fn new(bits: u32) -> AnswerGuard {
        AnswerGuard {
            span: if bits >= 64 { u64::MAX } else { 1 << bits },
            last_taken: None,
            sent_at_last_arrival: None,
        }
    }

    /// Called for each command that arrives when the plant's last frame is
    /// `last_sent`, with `cycle` the frame [`answered_cycle`] names (`None`
    /// when none): whether that frame is in doubt.
    #[inline]
    pub fn in_doubt(&mut self, last_sent: u64, cycle: Option<u64>) -> bool {
        let silent = self
            .sent_at_last_arrival
            .is_some_and(|s| last_sent.saturating_sub(s) >= self.span);
        self.sent_at_last_arrival = Some(last_sent);
        let Some(cycle) = cycle else { return false };
        // An older frame with the same bits that the controller may still be
        // answering: one after the last taken up, or that one again (a
        // controller without a new frame answers its last one again).
        let older_open =
            cycle >= self.span && self.last_taken.is_some_and(|t| cycle - self.span >= t);
        silent && older_open
    }

    /// The plant took up the command answering `cycle`.
    #[inline]
    pub fn taken(&mut self, cycle: u64) {
        self.last_taken = Some(cycle);
    }
}

/// Encoder and decoder of the damper command.
#[derive(Debug, Clone)]
pub struct CommandWire {
    layout: Layout,
    msg: MessageCodec,
    currents: [usize; 4],
    failsafe: usize,
    answers: usize,
    counter: usize,
    protection: Protection,
}

impl CommandWire {
    /// Resolves the command message of `layout` in `db`, from skyloop's bus plan.
    pub fn new(db: &Database, layout: Layout) -> Result<Self, DbcError> {
        let plan = skyloop_plan(db, layout)?;
        let m = &plan.messages[plan.command];
        let current = |corner| {
            m.sources
                .iter()
                .position(|s| matches!(*s, Source::Current { corner: c, .. } if c == corner))
                .ok_or_else(|| DbcError::Plan(format!("{} has no current {corner}", m.codec.name)))
        };
        Ok(CommandWire {
            layout,
            msg: m.codec.clone(),
            currents: [current(0)?, current(1)?, current(2)?, current(3)?],
            failsafe: signal_of(m, Source::Failsafe)?,
            answers: signal_of(m, Source::Link(LinkField::Answers))?,
            counter: signal_of(m, Source::Counter)?,
            protection: m.protection.clone(),
        })
    }

    /// The message it sends.
    pub fn message(&self) -> &MessageCodec {
        &self.msg
    }

    /// Encodes a command answering `cycle`; out-of-range currents are refused (the
    /// command is not sent) and counted.
    #[inline]
    pub fn encode(
        &self,
        c: &[f64; 4],
        failsafe: u8,
        cycle: u64,
        counter: u8,
        counters: &mut LinkCounters,
        out: &mut [u8; 64],
    ) -> Option<(u16, usize)> {
        out.fill(0);
        for i in 0..4 {
            if self.msg.signals[self.currents[i]]
                .encode(out, c[i])
                .is_err()
            {
                counters.refused += 1;
                return None;
            }
        }
        self.msg.signals[self.failsafe].put_raw(out, failsafe as u64);
        let answers = if self.layout == Layout::Fd {
            cycle & 0xFFFF_FFFF
        } else {
            cycle & 0x0F
        };
        self.msg.signals[self.answers].put_raw(out, answers);
        self.protection
            .protect(&self.msg, &mut out[..self.msg.size], counter & 0x0F);
        Some((self.msg.id, self.msg.size))
    }

    /// Decodes a received message, if it is the command.
    #[inline]
    pub fn take(
        &self,
        r: &Received,
        seq: &mut Sequence,
        counters: &mut LinkCounters,
    ) -> Option<CommandOnBus> {
        if r.id != self.msg.id {
            return None;
        }
        let d = &r.data[..r.len.min(64)];
        if r.len < self.msg.size || !self.protection.check(&self.msg, &d[..self.msg.size]).crc_ok {
            counters.corrupt += 1;
            return Some(CommandOnBus {
                current_cmd_a: [0.0; 4],
                failsafe: 0,
                answers: 0,
                link_ok: false,
                counter: 0,
                kernel_rx_ns: r.kernel_rx_ns,
            });
        }
        let counter = self.msg.signals[self.counter].get_raw(d) as u8;
        let verdict = seq.check(counter);
        let ok = counters.count(verdict);
        Some(CommandOnBus {
            current_cmd_a: self.currents.map(|s| self.msg.signals[s].decode(d)),
            failsafe: self.msg.signals[self.failsafe].get_raw(d) as u8,
            answers: self.msg.signals[self.answers].get_raw(d),
            link_ok: ok,
            counter,
            kernel_rx_ns: r.kernel_rx_ns,
        })
    }
}

/// Bits on the wire of one frame, worst-case bit stuffing included: classic CAN
/// with an 11-bit id is `47 + 8 n + floor((34 + 8 n - 1) / 4)`; CAN FD counts its
/// arbitration phase (29 bits, stuffed) at the nominal rate and its data phase
/// (data, stuff count, CRC-17/21 with fixed stuff bits, delimiters) at the data rate.
/// Returns (nominal-rate bits, data-rate bits).
pub fn frame_bits(payload: usize, fd: bool) -> (f64, f64) {
    let n = payload as f64;
    if !fd {
        let bits = 47.0 + 8.0 * n + ((34.0 + 8.0 * n - 1.0) / 4.0).floor();
        (bits, 0.0)
    } else {
        let crc = if payload > 16 { 21.0 } else { 17.0 };
        let arbitration = 29.0 + (28.0f64 / 4.0).floor() + 3.0 + 7.0 + 3.0; // SOF..BRS, stuffing, ACK, EOF, IFS
        let data = 4.0 + 8.0 * n + ((8.0 * n) / 4.0).floor() + 4.0 + crc + (crc / 4.0).ceil() + 2.0; // DLC, data, stuff, CRC
        (arbitration, data)
    }
}

/// Bus load (0..1) of frames of `payloads` bytes each sent every `period_s`.
pub fn bus_load(
    payloads: &[usize],
    fd: bool,
    period_s: f64,
    bitrate: f64,
    data_bitrate: f64,
) -> f64 {
    payloads
        .iter()
        .map(|&p| {
            let (nominal, data) = frame_bits(p, fd);
            (nominal / bitrate + if fd { data / data_bitrate } else { 0.0 }) / period_s
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_after_a_silent_span_whose_older_frame_is_unanswered_is_in_doubt() {
        let mut g = AnswerGuard::new(4);
        // Commands every frame: each answers the newest frame with its bits.
        for k in 1..=99 {
            assert!(!g.in_doubt(k, Some(k)));
            g.taken(k);
        }
        // The command for frame 100 comes 120 frames late: its bits name 212 as well.
        let named = answered_cycle(Some(220), 100 & 15, 4);
        assert_eq!(named, Some(212));
        assert!(g.in_doubt(220, named));
        // A command after a silence that names the last frame taken up again
        // may be a late repeat of that frame's answer: in doubt too.
        let mut h = AnswerGuard::new(4);
        assert!(!h.in_doubt(280, Some(280)));
        h.taken(280);
        assert!(h.in_doubt(300, Some(296)));
        // The controller then answers the newest frame again: taken at once.
        assert!(!g.in_doubt(221, Some(221)));
        g.taken(221);
        assert!(!g.in_doubt(222, Some(222)));
    }

    #[test]
    fn a_stalled_plant_or_a_first_command_is_not_in_doubt() {
        let mut g = AnswerGuard::new(4);
        // The first command, however late the controller starts.
        assert!(!g.in_doubt(40, Some(39)));
        g.taken(39);
        // The plant itself stalls: no frames, so no silence of the link.
        assert!(!g.in_doubt(41, Some(41)));
        g.taken(41);
        // 20 frames without a command, but the older frame with its bits was answered.
        assert!(!g.in_doubt(61, Some(56)));
        g.taken(56);
        // CAN FD's 32 bits never repeat within a run.
        let mut fd = AnswerGuard::new(32);
        fd.taken(1);
        assert!(!fd.in_doubt(5000, Some(4999)));
    }

    #[test]
    fn every_classic_counter_at_the_start_of_a_run() {
        // Frames 0..=k sent: counter a names k - ((k - a) mod 16), if that was sent.
        for k in 0..40u64 {
            for a in 0..16u64 {
                let want = (0..=k).rev().take(16).find(|c| c % 16 == a);
                assert_eq!(answered_cycle(Some(k), a, 4), want, "k {k} answers {a}");
            }
        }
    }

    #[test]
    fn frames_past_the_16_bit_wrap_keep_their_whole_cycle_and_the_due_ones_are_picked() {
        // A controller with a 3 ms period takes every third frame: `cycle % 3`
        // on the wrapped 16-bit value picks the wrong ones after 65.536 s.
        let db =
            Database::parse(std::path::Path::new("skyloop.dbc"), crate::can::SKYLOOP_DBC).unwrap();
        let wire = SensorWire::new(&db, Layout::Classic).unwrap();
        let (mut asm, mut counters) = (SensorAssembly::default(), LinkCounters::default());
        let mut out = [([0u8; 64], 0u16, 0usize); MAX_SENSOR_MESSAGES];
        let mut due = Vec::new();
        for k in 0..65_600u64 {
            // A frame lost now and then does not lose the count.
            if k % 997 == 5 {
                continue;
            }
            let n = wire.encode(&[0.0; CHANNELS], 0, k, &mut counters, &mut out);
            for (data, id, len) in out.iter().take(n) {
                let r = Received {
                    id: *id,
                    data: *data,
                    len: *len,
                    fd: *len > 8,
                    kernel_rx_ns: None,
                };
                if let Some(f) = wire.take(&r, &mut asm, &mut counters) {
                    assert_eq!(f.cycle, k, "frame {k}");
                    if k >= 65_500 && f.cycle % 3 == 0 {
                        due.push(f.cycle);
                    }
                }
            }
        }
        let want: Vec<u64> = (65_500..65_600).filter(|c| c % 3 == 0).collect();
        assert_eq!(due, want);
    }

    #[test]
    fn the_whole_cycle_is_the_nearest_to_the_last() {
        assert_eq!(whole_cycle(None, 7, 16), 7);
        assert_eq!(whole_cycle(Some(65_535), 0, 16), 65_536);
        assert_eq!(
            whole_cycle(Some(65_536), 65_535, 16),
            65_535,
            "a late repeat"
        );
        assert_eq!(whole_cycle(Some(3 * 65_536 + 10), 20, 16), 3 * 65_536 + 20);
        assert_eq!(
            whole_cycle(Some(10), 65_530, 16),
            65_530,
            "never below zero"
        );
        assert_eq!(whole_cycle(Some((1 << 32) - 1), 0, 32), 1 << 32);
    }

    #[test]
    fn classic_counters_after_a_wrap() {
        let k = 1_000_003u64; // counter 3
        assert_eq!(answered_cycle(Some(k), 3, 4), Some(k));
        assert_eq!(answered_cycle(Some(k), 2, 4), Some(k - 1));
        assert_eq!(answered_cycle(Some(k), 4, 4), Some(k - 15));
        assert_eq!(answered_cycle(Some(k), 16, 4), None, "wider than the field");
    }

    #[test]
    fn fd_answers_at_the_start_after_a_wrap_and_from_a_foreign_sender() {
        assert_eq!(answered_cycle(None, 0, 32), None, "nothing sent yet");
        assert_eq!(answered_cycle(Some(0), 0, 32), Some(0));
        assert_eq!(answered_cycle(Some(3), 3, 32), Some(3));
        assert_eq!(answered_cycle(Some(3), 0, 32), Some(0));
        // Ahead of the plant: the old `k - ((k - a) & mask)` wrapped to about u64::MAX here.
        for a in [4u64, 5, 100, 0xFFFF_FFF0, 0xFFFF_FFFF] {
            assert_eq!(
                answered_cycle(Some(3), a, 32),
                None,
                "answers {a} ahead of frame 3"
            );
        }
        // After the 32-bit field wrapped.
        let k = (1u64 << 32) + 5;
        assert_eq!(answered_cycle(Some(k), 5, 32), Some(k));
        assert_eq!(answered_cycle(Some(k), 0xFFFF_FFFF, 32), Some(k - 6));
        assert_eq!(answered_cycle(Some(k), 6, 32), None, "ahead by one");
        // Older than the plant keeps.
        assert_eq!(answered_cycle(Some(1000), 1000 - ANSWER_WINDOW, 32), None);
        assert_eq!(
            answered_cycle(Some(1000), 1000 - ANSWER_WINDOW + 1, 32),
            Some(1000 - ANSWER_WINDOW + 1)
        );
        // A spread of foreign values never names a frame the plant did not send.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..10_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let (k, a) = (x % 5000, (x >> 20) & 0xFFFF_FFFF);
            if let Some(c) = answered_cycle(Some(k), a, 32) {
                assert!(c <= k && k - c < ANSWER_WINDOW && c & 0xFFFF_FFFF == a);
            }
        }
    }
}

#[cfg(test)]
mod fuzz {
    use proptest::prelude::*;

    use super::*;
    use crate::can::codec::Database;
    use crate::can::e2e::{LinkCounters, Sequence};
    use crate::can::socket::Received;
    use crate::can::SKYLOOP_DBC;

    fn wires(layout: Layout) -> (SensorWire, CommandWire) {
        let db = Database::parse(std::path::Path::new("skyloop.dbc"), SKYLOOP_DBC).unwrap();
        (
            SensorWire::new(&db, layout).unwrap(),
            CommandWire::new(&db, layout).unwrap(),
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

        #[test]
        fn arbitrary_frames_never_panic_the_codec(id in 0u16..0x800, len in 0usize..=64, data in proptest::array::uniform32(any::<u8>()), fd in any::<bool>()) {
            let (sensor, command) = wires(if fd { Layout::Fd } else { Layout::Classic });
            let mut bytes = [0u8; 64];
            bytes[..32].copy_from_slice(&data);
            bytes[32..].copy_from_slice(&data);
            let r = Received { id, data: bytes, len, fd: len > 8, kernel_rx_ns: None };
            let (mut counters, mut seq, mut asm) = (LinkCounters::default(), Sequence::default(), SensorAssembly::default());
            let _ = command.take(&r, &mut seq, &mut counters);
            let _ = sensor.take(&r, &mut asm, &mut counters);
        }

        #[test]
        fn a_command_with_one_bit_flipped_is_never_taken_as_good(bit in 0usize..512, currents in proptest::array::uniform4(0.0f64..2.0), cycle in 0u64..100_000, fd in any::<bool>()) {
            let (_, command) = wires(if fd { Layout::Fd } else { Layout::Classic });
            let mut out = [0u8; 64];
            let mut counters = LinkCounters::default();
            let (id, size) = command.encode(&currents, 0, cycle, 1, &mut counters, &mut out).unwrap();
            let bit = bit % (size * 8);
            out[bit / 8] ^= 1 << (bit % 8);
            let r = Received { id, data: out, len: size, fd: size > 8, kernel_rx_ns: None };
            let mut seq = Sequence::default();
            // CRC-8/SAE-J1850 detects every single-bit error.
            let got = command.take(&r, &mut seq, &mut counters).unwrap();
            prop_assert!(!got.link_ok, "bit {bit} flipped and the frame passed");
        }

        #[test]
        fn an_answer_is_never_matched_to_a_frame_not_sent(last in proptest::option::of(0u64..1 << 40), answers in any::<u64>(), fd in any::<bool>()) {
            let bits = if fd { 32 } else { 4 };
            if let Some(c) = answered_cycle(last, answers, bits) {
                let k = last.unwrap();
                prop_assert!(c <= k && k - c < ANSWER_WINDOW);
                prop_assert_eq!(c & ((1u64 << bits) - 1), answers);
            }
        }
    }
}

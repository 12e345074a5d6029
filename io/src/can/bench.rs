//! The bench's end of a device under test's bus, as its [`BusPlan`] says:
//! which messages are due in a plant cycle, each encoded from the plant's
//! sensor frame and the residual values with its counter and CRC, and each
//! message of the ECU decoded and judged. No socket and no clock: the plant
//! node and replay add those. Nothing here allocates after [`BenchBus::new`].

use skyloop_core::channel::CHANNELS;
use skyloop_core::signals::SIGNAL_COUNT;

use super::e2e::{Reception, Sequence};
use super::plan::{BusPlan, Sender, Source};
use super::socket::Received;

/// Most signals a message of the plan may have (a 64-byte frame holds at most 512 one-bit signals).
pub const MAX_SIGNALS: usize = 512;

/// What one message did on the bus, for the summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MessageCounts {
    /// Frames put on the bus (the bench's messages), copies of a duplicate each counted.
    pub sent: u64,
    /// Frames not sent because a value was out of its signal's range or invalid.
    pub refused: u64,
    /// Frames received (the ECU's messages), whatever their verdict.
    pub received: u64,
    /// Received with a wrong CRC, or too short.
    pub corrupt: u64,
    /// Received with the counter of the last one again.
    pub repeated: u64,
    /// Frames missing from the counter sequence.
    pub lost: u64,
    /// Received with a value outside its signal's range.
    pub out_of_range: u64,
    /// Times it stopped coming for longer than its timeout.
    pub timeouts: u64,
}

/// A fault in one frame's content, applied as the bench encodes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFault {
    /// The signal (its index) keeps the value of the last frame sent.
    Stuck(usize),
    /// The signal goes out at a raw value beyond its range.
    OutOfRange(usize),
    /// The E2E counter of the last frame again.
    CounterRepeat,
    /// The E2E counter skips one value.
    CounterJump,
    /// The CRC byte inverted after the CRC was computed.
    WrongCrc,
}

/// What a received frame was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FromEcu {
    /// The damper command.
    Command {
        /// Currents (A), fl, fr, rl, rr.
        current_a: [f64; 4],
        /// The ECU's fail-safe code (0 when unmapped).
        failsafe: u8,
        /// It passed its E2E check in sequence and every value is in range.
        ok: bool,
        /// Its counter (0 unprotected).
        counter: u8,
    },
    /// Another message of the ECU's (status, diagnostics), recorded.
    Other {
        /// Its index in the plan.
        message: usize,
        /// It passed its checks.
        ok: bool,
    },
}

/// What the plant gives the bench's messages in one cycle.
#[derive(Debug, Clone, Copy)]
pub struct PlantValues<'a> {
    /// The sensor frame's values (SI), by channel: what a sensor message carries.
    pub sensors: &'a [f64; CHANNELS],
    /// The sensor frame's valid bits.
    pub valid: u32,
    /// Every plant signal (`skyloop_core::signals::SIGNALS`) after the
    /// cycle's step; only those beyond the sensor channels are read here.
    pub signals: &'a [f64; SIGNAL_COUNT],
}

/// The bench's end of the bus.
pub struct BenchBus {
    plan: BusPlan,
    /// The bench's messages in send order, the answered one last: a
    /// frame-triggered ECU has all the others of the cycle when it answers.
    order: Vec<usize>,
    period_cycles: Vec<u64>,
    counter: Vec<u8>,
    seq: Vec<Sequence>,
    /// The value of each set or start-valued signal, changeable while running.
    residual: Vec<Vec<f64>>,
    /// The latest decoded values of each ECU message, and the values of each
    /// bench message last sent.
    latest: Vec<Vec<f64>>,
    last_counter: Vec<u8>,
    encoded: Vec<u64>,
    /// What each message did, in plan order.
    pub counts: Vec<MessageCounts>,
}

impl BenchBus {
    /// The bench for `plan`, whose cycles are `step_ns` long.
    pub fn new(plan: BusPlan, step_ns: u64) -> BenchBus {
        let n = plan.messages.len();
        let mut order: Vec<usize> = (0..n)
            .filter(|&i| plan.messages[i].sender == Sender::Bench && Some(i) != plan.answers)
            .collect();
        order.extend(plan.answers);
        let residual = plan
            .messages
            .iter()
            .map(|m| {
                m.sources
                    .iter()
                    .map(|s| match *s {
                        Source::Set(v) | Source::Start(v) => v,
                        _ => 0.0,
                    })
                    .collect()
            })
            .collect();
        let latest = plan
            .messages
            .iter()
            .map(|m| vec![0.0; m.codec.signals.len()])
            .collect();
        BenchBus {
            period_cycles: plan
                .messages
                .iter()
                .map(|m| (m.period_ns / step_ns).max(1))
                .collect(),
            counter: vec![0; n],
            last_counter: vec![0; n],
            encoded: vec![0; n],
            seq: vec![Sequence::default(); n],
            counts: vec![MessageCounts::default(); n],
            residual,
            latest,
            order,
            plan,
        }
    }

    /// The plan.
    pub fn plan(&self) -> &BusPlan {
        &self.plan
    }

    /// The bench's messages due in `cycle`, in send order.
    #[inline]
    pub fn due(&self, cycle: u64) -> impl Iterator<Item = usize> + '_ {
        self.order
            .iter()
            .copied()
            .filter(move |&i| self.is_due(i, cycle))
    }

    /// Whether message `i` is due in `cycle` on its own period.
    #[inline]
    pub fn is_due(&self, i: usize, cycle: u64) -> bool {
        cycle % self.period_cycles[i] == 0
    }

    /// The bench's messages in send order, the answered one last.
    pub fn order(&self) -> &[usize] {
        &self.order
    }

    /// Whether `message` is the one the ECU's command answers.
    #[inline]
    pub fn is_answered(&self, message: usize) -> bool {
        self.plan.answers == Some(message)
    }

    /// Encodes bench message `i` from the plant's values into `out`, with
    /// its next counter and CRC; its id and length, or none when a value is
    /// invalid, not finite or outside its signal's range (counted: the frame
    /// is not sent, never sent wrong).
    #[inline]
    pub fn encode(
        &mut self,
        i: usize,
        plant: PlantValues<'_>,
        fault: Option<FrameFault>,
        out: &mut [u8; 64],
    ) -> Option<(u16, usize)> {
        let m = &self.plan.messages[i];
        let data = &mut out[..m.codec.size];
        data.fill(0);
        for (k, (s, src)) in m.codec.signals.iter().zip(&m.sources).enumerate() {
            if fault == Some(FrameFault::Stuck(k)) {
                // The last value sent is in range: it encodes again.
                let _ = s.encode(data, self.latest[i][k]);
                continue;
            }
            let v = match *src {
                Source::Plant {
                    quantity,
                    si_per_unit,
                } => {
                    let v = if quantity < CHANNELS {
                        if plant.valid & (1 << quantity) == 0 {
                            self.counts[i].refused += 1;
                            return None;
                        }
                        plant.sensors[quantity]
                    } else {
                        plant.signals[quantity]
                    };
                    v / si_per_unit
                }
                Source::Set(_) | Source::Start(_) => self.residual[i][k],
                _ => continue,
            };
            if s.encode(data, v).is_err() {
                self.counts[i].refused += 1;
                return None;
            }
            self.latest[i][k] = v;
        }
        if let Some(FrameFault::OutOfRange(k)) = fault {
            let s = &m.codec.signals[k];
            if let Some(raw) = s.raw_beyond_range() {
                s.put_raw(data, raw);
            }
        }
        let counter = match fault {
            Some(FrameFault::CounterRepeat) if self.encoded[i] > 0 => self.last_counter[i],
            Some(FrameFault::CounterJump) => m.protection.next_counter(&m.codec, self.counter[i]),
            _ => self.counter[i],
        };
        m.protection.protect(&m.codec, data, counter);
        if fault == Some(FrameFault::WrongCrc) {
            if let Some(b) = crc_byte(m) {
                data[b] ^= 0xFF;
            }
        }
        self.last_counter[i] = counter;
        self.counter[i] = m.protection.next_counter(&m.codec, counter);
        self.encoded[i] += 1;
        Some((m.codec.id, m.codec.size))
    }

    /// `copies` frames of message `i` went on the bus.
    #[inline]
    pub fn sent(&mut self, i: usize, copies: u64) {
        self.counts[i].sent += copies;
    }

    /// Decodes a frame of the ECU's; none when its id is no message the ECU sends.
    #[inline]
    pub fn take(&mut self, r: &Received) -> Option<FromEcu> {
        let i = self
            .plan
            .messages
            .iter()
            .position(|m| m.sender == Sender::Ecu && m.codec.id == r.id)?;
        let m = &self.plan.messages[i];
        let c = &mut self.counts[i];
        c.received += 1;
        let data = &r.data[..r.len.min(64)];
        let mut ok = true;
        let mut counter = 0;
        if r.len < m.codec.size {
            c.corrupt += 1;
            ok = false;
        } else {
            counter = m.protection.check(&m.codec, data).counter;
            match m.protection.receive(&m.codec, data, &mut self.seq[i]) {
                Reception::Ok | Reception::First => {}
                Reception::Lost(n) => c.lost += n as u64,
                Reception::Corrupt => {
                    c.corrupt += 1;
                    ok = false;
                }
                Reception::Repeated => {
                    c.repeated += 1;
                    ok = false;
                }
            }
        }
        let (mut current_a, mut failsafe) = ([0.0; 4], 0u8);
        if ok {
            let mut in_range = true;
            for (k, (s, src)) in m.codec.signals.iter().zip(&m.sources).enumerate() {
                let v = s.decode(data);
                in_range &= s.admits(v);
                self.latest[i][k] = v;
                match *src {
                    Source::Current {
                        corner,
                        si_per_unit,
                    } => current_a[corner] = v * si_per_unit,
                    Source::Failsafe => failsafe = v.clamp(0.0, 255.0) as u8,
                    _ => {}
                }
            }
            if !in_range {
                c.out_of_range += 1;
                ok = false;
            }
        }
        Some(if i == self.plan.command {
            FromEcu::Command {
                current_a,
                failsafe,
                ok,
                counter,
            }
        } else {
            FromEcu::Other { message: i, ok }
        })
    }

    /// The latest decoded values of message `i` (its signals in DBC order).
    pub fn latest(&self, i: usize) -> &[f64] {
        &self.latest[i]
    }

    /// The value a residual signal goes out with now.
    pub fn residual(&self, message: usize, signal: usize) -> f64 {
        self.residual[message][signal]
    }

    /// Sets a residual signal (a bench message's signal that is not mapped
    /// to the plant nor the protection's) to `value`, in its own unit.
    pub fn set(&mut self, message: usize, signal: usize, value: f64) -> Result<(), String> {
        let m = &self.plan.messages[message];
        let s = &m.codec.signals[signal];
        if !matches!(m.sources[signal], Source::Set(_) | Source::Start(_)) {
            return Err(format!(
                "{}.{} is not a residual signal the bench sets",
                m.codec.name, s.name
            ));
        }
        if !s.admits(value) {
            return Err(format!(
                "{}.{}: {value} is outside [{}, {}] {}",
                m.codec.name, s.name, s.min, s.max, s.unit
            ));
        }
        self.residual[message][signal] = value;
        Ok(())
    }
}

/// The payload byte of a message's CRC, if it has one.
fn crc_byte(m: &super::plan::PlannedMessage) -> Option<usize> {
    let k = m.sources.iter().position(|s| *s == Source::Crc)?;
    m.codec.signals[k].whole_byte()
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::Path;

    use super::*;
    use crate::can::codec::Database;
    use crate::can::plan::{BusConfig, E2eConfig};

    const DBC: &str = r#"VERSION ""
NS_ :
BS_:
BU_: BENCH DUT
BO_ 288 Acc: 8 BENCH
 SG_ AccFl : 0|12@1- (0.02,0) [-30|30] "m/s^2" DUT
 SG_ Speed : 16|16@1+ (0.01,0) [0|655.35] "km/h" DUT
 SG_ Mode : 32|2@1+ (1,0) [0|3] "" DUT
 SG_ LoadFl : 36|8@1+ (0.1,0) [0|25.5] "kN" DUT
 SG_ AccCounter : 48|4@1+ (1,0) [0|15] "" DUT
 SG_ AccCrc : 56|8@1+ (1,0) [0|255] "" DUT
BO_ 512 Cmd: 8 DUT
 SG_ IFl : 7|12@0+ (1,0) [0|2500] "mA" BENCH
 SG_ IFr : 11|12@0+ (1,0) [0|2500] "mA" BENCH
 SG_ IRl : 24|12@1+ (1,0) [0|2500] "mA" BENCH
 SG_ IRr : 36|12@1+ (1,0) [0|2500] "mA" BENCH
BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_DEF_ SG_ "GenSigStartValue" INT 0 65535;
BA_DEF_DEF_ "GenMsgCycleTime" 0;
BA_DEF_DEF_ "GenSigStartValue" 0;
BA_ "GenMsgCycleTime" BO_ 288 20;
BA_ "GenMsgCycleTime" BO_ 512 10;
BA_ "GenSigStartValue" SG_ 288 Mode 2;
"#;

    fn config() -> BusConfig {
        let map = [
            ("Acc.AccFl", "accel_fl_mps2"),
            ("Acc.Speed", "speed_mps"),
            ("Acc.LoadFl", "tyre_force_fl_n"),
            ("Cmd.IFl", "current_fl_a"),
            ("Cmd.IFr", "current_fr_a"),
            ("Cmd.IRl", "current_rl_a"),
            ("Cmd.IRr", "current_rr_a"),
        ];
        BusConfig {
            dbc: "test.dbc".into(),
            ecu: "DUT".into(),
            map: map
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect(),
            e2e: BTreeMap::from([(
                "Acc".to_string(),
                E2eConfig::Profile2 {
                    counter: "AccCounter".into(),
                    crc: "AccCrc".into(),
                    data_ids: (0x41..=0x50).collect(),
                },
            )]),
            timeout_periods: 2.5,
            ..BusConfig::default()
        }
    }

    /// Every sensor channel valid.
    fn plant<'a>(values: &'a [f64; CHANNELS], state: &'a [f64; SIGNAL_COUNT]) -> PlantValues<'a> {
        PlantValues {
            sensors: values,
            valid: u32::MAX,
            signals: state,
        }
    }

    fn bench() -> BenchBus {
        let db = Database::parse(Path::new("test.dbc"), DBC).unwrap();
        BenchBus::new(BusPlan::resolve_in(&db, &config()).unwrap(), 1_000_000)
    }

    #[test]
    fn a_mapped_value_goes_out_in_the_signals_unit_with_its_protection() {
        let mut b = bench();
        let acc = b.plan().index("Acc").unwrap();
        assert_eq!(b.due(0).collect::<Vec<_>>(), vec![acc]);
        assert_eq!(b.due(10).count(), 0, "a 20 ms message is not due at 10 ms");
        let mut values = [0.0; CHANNELS];
        values[0] = 1.0; // accel_fl_mps2
        values[12] = 25.0; // speed_mps: 90 km/h
        let mut state = [0.0; SIGNAL_COUNT];
        state[skyloop_core::signals::signal("tyre_force_fl_n").unwrap()] = 4_000.0;
        // The plant state's speed is not what the sensor measured: the sensor's goes out.
        state[12] = 99.0;
        let mut out = [0u8; 64];
        b.encode(acc, plant(&values, &state), None, &mut out)
            .unwrap();
        let m = &b.plan().messages[acc];
        let sig = |n: &str| m.codec.signals[m.codec.signal(n).unwrap()].decode(&out);
        assert!((sig("AccFl") - 1.0).abs() < 0.011);
        assert!((sig("Speed") - 90.0).abs() < 0.006, "{}", sig("Speed"));
        assert_eq!(sig("Mode"), 2.0, "the DBC's start value");
        assert!(
            (sig("LoadFl") - 4.0).abs() < 1e-9,
            "4000 N in kN: {}",
            sig("LoadFl")
        );
        assert!(m.protection.check(&m.codec, &out[..8]).crc_ok);
        // 41 m/s^2 is beyond the signal's range [-30, 30]: refused and counted, not sent.
        values[0] = 41.0;
        assert!(b
            .encode(acc, plant(&values, &state), None, &mut out)
            .is_none());
        assert_eq!(b.counts[acc].refused, 1);
        // A tyre force of 30 kN is beyond [0, 25.5] kN: refused too.
        values[0] = 1.0;
        state[skyloop_core::signals::signal("tyre_force_fl_n").unwrap()] = 30_000.0;
        assert!(b
            .encode(acc, plant(&values, &state), None, &mut out)
            .is_none());
        assert_eq!(b.counts[acc].refused, 2);
    }

    #[test]
    fn each_frame_fault_is_what_a_receiver_sees() {
        let mut b = bench();
        let acc = b.plan().index("Acc").unwrap();
        let m = b.plan().messages[acc].clone();
        let speed = m.codec.signal("Speed").unwrap();
        let mut values = [0.0; CHANNELS];
        let mut out = [0u8; 64];
        let mut seq = crate::can::e2e::Sequence::default();
        let state = [0.0; SIGNAL_COUNT];
        let mut send = |b: &mut BenchBus, v: f64, f: Option<FrameFault>| {
            values[12] = v;
            b.encode(acc, plant(&values, &state), f, &mut out).unwrap();
            let r = m.protection.receive(&m.codec, &out[..8], &mut seq);
            (r, m.codec.signals[speed].decode(&out))
        };
        assert_eq!(send(&mut b, 10.0, None).0, Reception::First);
        // Stuck: the speed of the last frame, whatever the plant says.
        let (r, v) = send(&mut b, 20.0, Some(FrameFault::Stuck(speed)));
        assert_eq!(r, Reception::Ok);
        assert!((v - 36.0).abs() < 0.01, "{v}");
        let (r, _) = send(&mut b, 20.0, Some(FrameFault::CounterRepeat));
        assert_eq!(r, Reception::Repeated);
        assert_eq!(send(&mut b, 20.0, None).0, Reception::Ok);
        assert_eq!(
            send(&mut b, 20.0, Some(FrameFault::CounterJump)).0,
            Reception::Lost(1)
        );
        assert_eq!(
            send(&mut b, 20.0, Some(FrameFault::WrongCrc)).0,
            Reception::Corrupt
        );
        // Out of range: a raw value past 655.35 km/h cannot be; here the
        // range covers every raw value, so the fault has nothing to send
        // beyond it and the frame goes out as it is.
        let (_, v) = send(&mut b, 20.0, Some(FrameFault::OutOfRange(speed)));
        assert!((v - 72.0).abs() < 0.01);
        let fl = m.codec.signal("AccFl").unwrap();
        let (_, _) = send(&mut b, 20.0, Some(FrameFault::OutOfRange(fl)));
        let a = m.codec.signals[fl].decode(&out);
        assert!(!m.codec.signals[fl].admits(a), "{a} is in range");
    }

    #[test]
    fn the_command_comes_off_the_bus_in_amperes() {
        let mut b = bench();
        let cmd = b.plan().command;
        let m = b.plan().messages[cmd].codec.clone();
        let mut data = [0u8; 64];
        for (name, ma) in [
            ("IFl", 2000.0),
            ("IFr", 100.0),
            ("IRl", 0.0),
            ("IRr", 2500.0),
        ] {
            m.signals[m.signal(name).unwrap()]
                .encode(&mut data, ma)
                .unwrap();
        }
        let r = Received {
            id: m.id,
            data,
            len: 8,
            fd: false,
            kernel_rx_ns: None,
        };
        let Some(FromEcu::Command { current_a, ok, .. }) = b.take(&r) else {
            panic!("not the command")
        };
        assert!(ok);
        assert_eq!(current_a, [2.0, 0.1, 0.0, 2.5]);
        let short = Received { len: 3, ..r };
        assert!(matches!(
            b.take(&short),
            Some(FromEcu::Command { ok: false, .. })
        ));
        assert_eq!(b.counts[cmd].corrupt, 1);
    }
}

//! End-to-end protection in the manner of the AUTOSAR E2E profiles: a 4-bit
//! alive counter and a CRC-8 SAE J1850 over the CAN id and the payload.

use crc::{Crc, CRC_8_SAE_J1850};

const J1850: Crc<u8> = Crc::<u8>::new(&CRC_8_SAE_J1850);

/// CRC-8 SAE J1850 over the id (low byte, high byte) and every byte of `payload` but `crc_byte`.
#[inline]
pub fn crc8(id: u16, payload: &[u8], crc_byte: usize) -> u8 {
    let mut d = J1850.digest();
    d.update(&id.to_le_bytes());
    d.update(&payload[..crc_byte]);
    d.update(&payload[crc_byte + 1..]);
    d.finalize()
}

/// The verdict on one received message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reception {
    /// Good: the next counter value, CRC right.
    Ok,
    /// The first message seen.
    First,
    /// The CRC is wrong.
    Corrupt,
    /// The same counter again: a repeated frame.
    Repeated,
    /// The counter jumped: this many messages were lost.
    Lost(u8),
}

/// Checks the counter sequence of one message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sequence {
    last: Option<u8>,
}

impl Sequence {
    /// Judges a message with a correct CRC and `counter` (4 bits).
    #[inline]
    pub fn check(&mut self, counter: u8) -> Reception {
        let v = match self.last {
            None => Reception::First,
            Some(l) => match counter.wrapping_sub(l) & 0x0F {
                0 => Reception::Repeated,
                1 => Reception::Ok,
                n => Reception::Lost(n - 1),
            },
        };
        if v != Reception::Repeated {
            self.last = Some(counter);
        }
        v
    }

    /// Judges a message with a correct CRC and `counter`, for a counter that
    /// steps modulo `modulus`: 15 for AUTOSAR Profile 1 (0..=14), 16 for the
    /// other 4-bit counters, up to 256 for 8 bits (what
    /// [`Protection::counter_modulus`](super::protection::Protection::counter_modulus)
    /// gives). A modulus of 1 or less means no counter: every message after the
    /// first is Ok. A counter at or past the modulus is taken modulo it.
    #[inline]
    pub fn check_mod(&mut self, counter: u8, modulus: u16) -> Reception {
        if modulus <= 1 {
            let v = if self.last.is_none() {
                Reception::First
            } else {
                Reception::Ok
            };
            self.last = Some(0);
            return v;
        }
        // Past 256 a gap would not fit Lost's u8, and no 8-bit counter needs it.
        let m = modulus.min(256);
        let c = counter as u16 % m;
        let v = match self.last {
            None => Reception::First,
            Some(l) => match (c + m - l as u16 % m) % m {
                0 => Reception::Repeated,
                1 => Reception::Ok,
                n => Reception::Lost((n - 1) as u8),
            },
        };
        if v != Reception::Repeated {
            self.last = Some(c as u8);
        }
        v
    }
}

/// What a receiver counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LinkCounters {
    /// Messages received whole and in sequence.
    pub ok: u64,
    /// Messages with a wrong CRC.
    pub corrupt: u64,
    /// Repeated messages.
    pub repeated: u64,
    /// Messages missing from the sequence.
    pub lost: u64,
    /// Messages that arrived too late to use.
    pub stale: u64,
    /// Commands answering no frame the receiver sent (ahead of it, before its
    /// start, or older than it keeps): forged, foreign or misrouted.
    pub unmatched: u64,
    /// Cycles with nothing at all.
    pub timeouts: u64,
    /// Values out of their signal's range, refused before sending.
    pub refused: u64,
    /// Sends the socket refused (bus off, buffer full).
    pub send_errors: u64,
    /// Messages the receiving socket's full queue dropped, as the kernel
    /// counts them (`SO_RXQ_OVFL`): the cause of most `lost` on a stalled node.
    #[serde(default)]
    pub dropped: u64,
}

impl LinkCounters {
    /// Messages received but refused by a check: corrupt, stale, repeated or
    /// unmatched (what the receiver's slot sees as a link fault).
    #[inline]
    pub fn refused_frames(&self) -> u64 {
        self.corrupt + self.stale + self.repeated + self.unmatched
    }

    /// Every error of the link: the refused messages, the lost ones and the
    /// cycles with nothing at all (the summary's `can.link_errors`).
    #[inline]
    pub fn errors(&self) -> u64 {
        self.refused_frames() + self.lost + self.timeouts
    }

    /// Counts a verdict; returns whether the message is usable.
    #[inline]
    pub fn count(&mut self, v: Reception) -> bool {
        match v {
            Reception::Ok | Reception::First => {
                self.ok += 1;
                true
            }
            Reception::Corrupt => {
                self.corrupt += 1;
                false
            }
            Reception::Repeated => {
                self.repeated += 1;
                false
            }
            Reception::Lost(n) => {
                self.lost += n as u64;
                self.ok += 1;
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_counter_sequence_across_its_wrap() {
        let mut s = Sequence::default();
        assert_eq!(s.check(14), Reception::First);
        assert_eq!(s.check(15), Reception::Ok);
        assert_eq!(s.check(0), Reception::Ok, "15 -> 0 is the next value");
        assert_eq!(s.check(0), Reception::Repeated);
        assert_eq!(
            s.check(1),
            Reception::Ok,
            "a repeat does not move the sequence"
        );
        assert_eq!(s.check(4), Reception::Lost(2));
        assert_eq!(
            s.check(3),
            Reception::Lost(14),
            "a step back reads as a long gap"
        );
    }

    #[test]
    fn counters_count_each_verdict_once() {
        let mut c = LinkCounters::default();
        assert!(c.count(Reception::First));
        assert!(c.count(Reception::Ok));
        assert!(!c.count(Reception::Repeated));
        assert!(!c.count(Reception::Corrupt));
        assert!(
            !c.count(Reception::Lost(3)),
            "after a gap the message itself arrived, but the link is not clean"
        );
        assert_eq!((c.ok, c.repeated, c.corrupt, c.lost), (3, 1, 1, 3));
    }

    #[test]
    fn j1850_check_value_and_the_crc_byte_left_out() {
        // The catalogue check value of CRC-8/SAE-J1850 over "123456789" is 0x4B.
        assert_eq!(J1850.checksum(b"123456789"), 0x4B);
        let mut frame = [0x11u8, 0x22, 0x33, 0x00];
        let crc = crc8(0x123, &frame, 3);
        frame[3] = crc;
        assert_eq!(
            crc8(0x123, &frame, 3),
            crc,
            "the CRC byte itself does not count"
        );
        frame[0] ^= 1;
        assert_ne!(crc8(0x123, &frame, 3), crc);
    }
}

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
pub enum Verdict {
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
    pub fn check(&mut self, counter: u8) -> Verdict {
        let v = match self.last {
            None => Verdict::First,
            Some(l) => match counter.wrapping_sub(l) & 0x0F {
                0 => Verdict::Repeated,
                1 => Verdict::Ok,
                n => Verdict::Lost(n - 1),
            },
        };
        if v != Verdict::Repeated {
            self.last = Some(counter);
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
}

impl LinkCounters {
    /// Counts a verdict; returns whether the message is usable.
    #[inline]
    pub fn count(&mut self, v: Verdict) -> bool {
        match v {
            Verdict::Ok | Verdict::First => {
                self.ok += 1;
                true
            }
            Verdict::Corrupt => {
                self.corrupt += 1;
                false
            }
            Verdict::Repeated => {
                self.repeated += 1;
                false
            }
            Verdict::Lost(n) => {
                self.lost += n as u64;
                self.ok += 1;
                false
            }
        }
    }
}

//! End-to-end protection chosen per CAN message: none, skyloop's own scheme,
//! AUTOSAR E2E Profile 1 or 2, or a supplier's own counter plus CRC-8.
//!
//! The counter and the CRC are signals of the message (indices into
//! [`MessageCodec::signals`]), so they sit wherever the DBC puts them. The CRC
//! always covers every payload byte but its own, in payload order; with the
//! CRC in byte 0, as AUTOSAR's Profile 2 fixes it and Profile 1 configures it
//! by default, that is exactly AUTOSAR's byte sequence.
//!
//! Where the rules come from:
//! - the CRCs: AUTOSAR CP "Specification of CRC Routines" (SWS_CRCLibrary,
//!   R20-11), 8-bit SAE J1850 and 8-bit 0x2F polynomial (8H2F) routines; the
//!   tests check its published test results;
//! - the profiles: AUTOSAR FO "E2E Protocol Specification" (PRS_E2EProtocol,
//!   R20-11), Profiles 1 and 2, as implemented by the reference package
//!   autosar-e2e (PyPI; its `src/e2e/p01.c` and `src/e2e/p02.c`) and by the C
//!   library torsko/autosar-e2e (`e2e/src/E2E_P01.c`), which agree; the tests
//!   compare protected payloads with the Python package byte for byte.
//!
//! [`Protection::validate`] runs once at set-up; [`Protection::protect`] and
//! [`Protection::check`] then allocate nothing and may index the payload
//! without further checks.

use crc::{Algorithm, Crc, NoTable, CRC_8_AUTOSAR, CRC_8_SAE_J1850};

use super::codec::MessageCodec;
use super::e2e::{self, Reception, Sequence};

const J1850: Crc<u8> = Crc::<u8>::new(&CRC_8_SAE_J1850);
const H2F: Crc<u8> = Crc::<u8>::new(&CRC_8_AUTOSAR);

/// How one message is protected end to end.
#[derive(Debug, Clone, PartialEq)]
pub enum Protection {
    /// No counter, no CRC: every message passes.
    None,
    /// skyloop's own scheme (what [`e2e::crc8`] does): a 4-bit counter 0..=15
    /// and CRC-8 SAE J1850 (poly 0x1D, init 0xFF, final XOR 0xFF, not
    /// reflected) over the CAN id (low byte, high byte) and then every payload
    /// byte but the CRC byte.
    Skyloop {
        /// Index of the counter signal (4 to 8 bits).
        counter: usize,
        /// Index of the CRC signal (one whole byte).
        crc: usize,
    },
    /// AUTOSAR E2E Profile 1 (PRS_E2EProtocol R20-11, Profile 1).
    ///
    /// Counter: 4 bits, 0..=14, the sender steps 14 -> 0; 15 is never sent and
    /// the receiver refuses it.
    ///
    /// CRC: AUTOSAR chains `Crc_CalculateCRC8` (SAE J1850, poly 0x1D) from
    /// start value 0xFF with `IsFirstCall = FALSE`, which starts the register
    /// at 0x00, and XORs the final result with 0xFF, which undoes J1850's final
    /// XOR. So: poly 0x1D, init 0x00, no final XOR, not reflected, over
    /// 1. the data ID, by [`DataIdMode`]: Both = low byte then high byte;
    ///    Low = low byte only; Alternating = low byte when the counter is even,
    ///    high byte when odd; Nibble = low byte then a 0x00 byte;
    /// 2. the payload bytes before the CRC byte, then those after it.
    ///
    /// In Nibble mode the low nibble of the data ID's high byte is also sent,
    /// in its own 4-bit signal (written before the CRC, so the CRC covers it),
    /// and the receiver refuses a message whose nibble differs.
    Profile1 {
        /// Index of the counter signal (4 to 8 bits).
        counter: usize,
        /// Index of the CRC signal (one whole byte).
        crc: usize,
        /// The 16-bit data ID, never sent whole.
        data_id: u16,
        /// Which bytes of the data ID the CRC covers.
        mode: DataIdMode,
    },
    /// AUTOSAR E2E Profile 2 (PRS_E2EProtocol R20-11, Profile 2).
    ///
    /// Counter: 4 bits, 0..=15, the sender steps 15 -> 0.
    ///
    /// CRC: `Crc_CalculateCRC8H2F` (poly 0x2F, init 0xFF, final XOR 0xFF, not
    /// reflected: the catalogue's CRC-8/AUTOSAR) over the payload bytes but
    /// the CRC byte (AUTOSAR: bytes 1.. with the CRC in byte 0), continued
    /// (`IsFirstCall = FALSE`) over one byte, `data_ids[counter]`.
    Profile2 {
        /// Index of the counter signal (4 to 8 bits).
        counter: usize,
        /// Index of the CRC signal (one whole byte).
        crc: usize,
        /// AUTOSAR's DataIDList: the data ID for each counter value.
        data_ids: [u8; 16],
    },
    /// A supplier's own "counter plus checksum": a counter of the counter
    /// signal's width w (1 to 8 bits, 0..2^w - 1, wrapping to 0) and a width-8
    /// CRC with the given parameters (as the CRC catalogue defines them) over,
    /// if `over_id`, the CAN id (low byte, high byte), then every payload byte
    /// but the CRC byte.
    Custom {
        /// Index of the counter signal (1 to 8 bits).
        counter: usize,
        /// Index of the CRC signal (one whole byte).
        crc: usize,
        /// The CRC.
        params: CrcParams,
        /// Whether the CAN id (low byte, high byte) is fed first.
        over_id: bool,
    },
}

/// How AUTOSAR Profile 1 puts its 16-bit data ID into the CRC
/// (`E2E_P01DataIDMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataIdMode {
    /// Low byte, then high byte (`E2E_P01_DATAID_BOTH`, variant 1A).
    Both,
    /// Low byte only, for 8-bit IDs (`E2E_P01_DATAID_LOW`).
    Low,
    /// Low byte for an even counter, high byte for an odd one
    /// (`E2E_P01_DATAID_ALT`, variant 1B).
    Alternating,
    /// Low byte then 0x00 in the CRC, and the high byte's low nibble sent in
    /// the given 4-bit signal, for IDs up to 12 bits (`E2E_P01_DATAID_NIBBLE`,
    /// variant 1C).
    Nibble {
        /// Index of the 4-bit signal carrying the nibble.
        nibble: usize,
    },
}

/// A width-8 CRC, with the CRC catalogue's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CrcParams {
    /// The generator polynomial without its x^8 term (x^0 is bit 0).
    pub poly: u8,
    /// The register before the first byte.
    pub init: u8,
    /// Whether each byte is read least significant bit first.
    pub refin: bool,
    /// Whether the register is reflected before the final XOR.
    pub refout: bool,
    /// XORed onto the result.
    pub xorout: u8,
}

/// One entry per (poly, refin, refout), init and final XOR 0: `crc::Crc::new`
/// wants a `&'static Algorithm`, and init and the final XOR can be applied at
/// each call (`digest_with_initial`, a XOR after `finalize`), so these 1024
/// entries (8 KiB) serve every [`CrcParams`] without allocating or leaking.
static CUSTOM: [Algorithm<u8>; 1024] = custom_algorithms();

const fn custom_algorithms() -> [Algorithm<u8>; 1024] {
    // check and residue are what the catalogue publishes; the crc crate
    // computes with neither.
    let blank = Algorithm {
        width: 8,
        poly: 0,
        init: 0,
        refin: false,
        refout: false,
        xorout: 0,
        check: 0,
        residue: 0,
    };
    let mut all = [blank; 1024];
    let mut i = 0;
    while i < all.len() {
        all[i] = Algorithm {
            poly: (i >> 2) as u8,
            refin: i & 2 != 0,
            refout: i & 1 != 0,
            ..blank
        };
        i += 1;
    }
    all
}

impl CrcParams {
    /// A bit-at-a-time CRC engine: no table to build, nothing to store.
    #[inline]
    fn engine(&self) -> Crc<u8, NoTable> {
        let i = (self.poly as usize) << 2 | (self.refin as usize) << 1 | self.refout as usize;
        Crc::<u8, NoTable>::new(&CUSTOM[i])
    }

    /// The CRC of `parts`, one after the other.
    #[inline]
    fn over(&self, parts: &[&[u8]]) -> u8 {
        let engine = self.engine();
        let mut d = engine.digest_with_initial(self.init);
        for p in parts {
            d.update(p);
        }
        d.finalize() ^ self.xorout
    }

    /// The CRC of `bytes`.
    #[inline]
    pub fn checksum(&self, bytes: &[u8]) -> u8 {
        self.over(&[bytes])
    }
}

/// What the receiver reads from one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Checked {
    /// The CRC matches (and, for Profile 1, the counter is in 0..=14 and a
    /// Nibble-mode data ID nibble is right).
    pub crc_ok: bool,
    /// The counter received (0 when there is none).
    pub counter: u8,
}

/// A protection that does not fit its message.
#[derive(Debug, thiserror::Error)]
pub enum ProtectionError {
    /// A signal index past the message's signals.
    #[error(
        "message {message}: {protection} protection names signal {index}, \
         but the message has {count} signals"
    )]
    NoSignal {
        /// The message.
        message: String,
        /// The protection's name.
        protection: &'static str,
        /// The index asked for.
        index: usize,
        /// How many signals the message has.
        count: usize,
    },
    /// The CRC signal is not one whole payload byte.
    #[error(
        "message {message} signal {signal}: a CRC must fill exactly one whole byte \
         of the {size}-byte payload"
    )]
    CrcNotAByte {
        /// The message.
        message: String,
        /// The signal.
        signal: String,
        /// The payload size (bytes).
        size: usize,
    },
    /// The counter signal is wider than 8 bits.
    #[error("message {message} signal {signal}: a counter of {bits} bits is wider than 8")]
    CounterTooWide {
        /// The message.
        message: String,
        /// The signal.
        signal: String,
        /// Its width (bits).
        bits: u32,
    },
    /// A 4-bit profile's counter signal has fewer than 4 bits.
    #[error(
        "message {message} signal {signal}: {protection} needs a counter of at least \
         4 bits, this one has {bits}"
    )]
    CounterTooNarrow {
        /// The message.
        message: String,
        /// The signal.
        signal: String,
        /// The protection's name.
        protection: &'static str,
        /// Its width (bits).
        bits: u32,
    },
    /// Profile 1's Nibble-mode signal is not 4 bits.
    #[error("message {message} signal {signal}: a data ID nibble must be 4 bits, not {bits}")]
    NibbleNotFourBits {
        /// The message.
        message: String,
        /// The signal.
        signal: String,
        /// Its width (bits).
        bits: u32,
    },
    /// Two of the protection's signals share payload bits.
    #[error("message {message} signal {signal}: shares payload bits with signal {other}")]
    Overlap {
        /// The message.
        message: String,
        /// The signal.
        signal: String,
        /// The signal it overlaps.
        other: String,
    },
    /// A custom CRC polynomial without its x^0 term (bit 0), which would not
    /// even catch every single-bit error.
    #[error("message {message} signal {signal}: CRC polynomial {poly:#04x} lacks its x^0 term")]
    EvenPolynomial {
        /// The message.
        message: String,
        /// The CRC signal.
        signal: String,
        /// The polynomial.
        poly: u8,
    },
}

/// The payload byte of the CRC signal, as `validate` found it.
#[inline]
fn crc_byte(msg: &MessageCodec, crc: usize) -> usize {
    msg.signals[crc]
        .whole_byte()
        .expect("Protection::validate accepted a CRC signal of one whole byte")
}

impl Protection {
    /// Its name, for printing.
    pub fn name(&self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Skyloop { .. } => "skyloop",
            Self::Profile1 { .. } => "profile1",
            Self::Profile2 { .. } => "profile2",
            Self::Custom { .. } => "custom",
        }
    }

    /// The counter and CRC signal indices, if it has them.
    #[inline]
    fn signals(&self) -> Option<(usize, usize)> {
        match *self {
            Self::None => None,
            Self::Skyloop { counter, crc }
            | Self::Profile1 { counter, crc, .. }
            | Self::Profile2 { counter, crc, .. }
            | Self::Custom { counter, crc, .. } => Some((counter, crc)),
        }
    }

    /// How many counter values there are, the sender steps through
    /// 0..modulus and wraps to 0: 15 for Profile 1, 16 for Profile 2 and
    /// skyloop, 2^w for a custom counter of w bits (up to 256, hence `u16`),
    /// 1 for none. Feed it to [`Sequence::check_mod`].
    #[inline]
    pub fn counter_modulus(&self, msg: &MessageCodec) -> u16 {
        match *self {
            Self::None => 1,
            Self::Profile1 { .. } => 15,
            Self::Skyloop { .. } | Self::Profile2 { .. } => 16,
            Self::Custom { counter, .. } => 1 << msg.signals[counter].width().min(8),
        }
    }

    /// The counter to send after `counter`.
    #[inline]
    pub fn next_counter(&self, msg: &MessageCodec, counter: u8) -> u8 {
        ((counter as u16 + 1) % self.counter_modulus(msg)) as u8
    }

    /// Writes the counter and then the CRC into `data`, the payload of `msg`
    /// (its first `msg.size` bytes). `counter` is reduced modulo
    /// [`counter_modulus`](Self::counter_modulus); step it with
    /// [`next_counter`](Self::next_counter), since a free-running `u8` would
    /// skip at its own wrap (256 is no multiple of 15).
    ///
    /// # Panics
    /// If the protection did not pass [`validate`](Self::validate) for `msg`,
    /// or `data` is shorter than the payload.
    #[inline]
    pub fn protect(&self, msg: &MessageCodec, data: &mut [u8], counter: u8) {
        let Some((ci, crci)) = self.signals() else {
            return;
        };
        let data = &mut data[..msg.size];
        let counter = (counter as u16 % self.counter_modulus(msg)) as u8;
        msg.signals[ci].put_raw(data, counter as u64);
        if let Self::Profile1 {
            data_id,
            mode: DataIdMode::Nibble { nibble },
            ..
        } = *self
        {
            msg.signals[nibble].put_raw(data, ((data_id >> 8) & 0x0F) as u64);
        }
        let byte = crc_byte(msg, crci);
        data[byte] = self.crc_of(msg, data, byte, counter);
    }

    /// Reads the counter of `data`, the payload of `msg`, and checks its CRC.
    /// For [`Protection::None`]: CRC good, counter 0.
    ///
    /// # Panics
    /// As [`protect`](Self::protect).
    #[inline]
    pub fn check(&self, msg: &MessageCodec, data: &[u8]) -> Checked {
        let Some((ci, crci)) = self.signals() else {
            return Checked {
                crc_ok: true,
                counter: 0,
            };
        };
        let data = &data[..msg.size];
        // validate keeps counters to 8 bits.
        let counter = msg.signals[ci].get_raw(data) as u8;
        let nibble_ok = match *self {
            Self::Profile1 {
                data_id,
                mode: DataIdMode::Nibble { nibble },
                ..
            } => msg.signals[nibble].get_raw(data) == ((data_id >> 8) & 0x0F) as u64,
            _ => true,
        };
        let byte = crc_byte(msg, crci);
        // A counter no sender sends (15 in Profile 1) is refused as AUTOSAR's
        // E2E_P01Check does, before its CRC is looked at.
        let crc_ok = (counter as u16) < self.counter_modulus(msg)
            && nibble_ok
            && data[byte] == self.crc_of(msg, data, byte, counter);
        Checked { crc_ok, counter }
    }

    /// The receiver's verdict on one message: [`Reception::Corrupt`] if
    /// [`check`](Self::check) fails, else `seq` judges the counter.
    #[inline]
    pub fn receive(&self, msg: &MessageCodec, data: &[u8], seq: &mut Sequence) -> Reception {
        let c = self.check(msg, data);
        if !c.crc_ok {
            return Reception::Corrupt;
        }
        seq.check_mod(c.counter, self.counter_modulus(msg))
    }

    /// The CRC of `data` (the payload) for the counter `counter`, leaving out
    /// `data[byte]`.
    #[inline]
    fn crc_of(&self, msg: &MessageCodec, data: &[u8], byte: usize, counter: u8) -> u8 {
        let (before, after) = (&data[..byte], &data[byte + 1..]);
        match *self {
            Self::None => 0,
            Self::Skyloop { .. } => e2e::crc8(msg.id, data, byte),
            Self::Profile1 { data_id, mode, .. } => {
                let [lo, hi] = data_id.to_le_bytes();
                // J1850 from register 0x00, its final XOR 0xFF undone (see the
                // variant's doc).
                let mut d = J1850.digest_with_initial(0x00);
                match mode {
                    DataIdMode::Both => d.update(&[lo, hi]),
                    DataIdMode::Low => d.update(&[lo]),
                    DataIdMode::Alternating => d.update(&[if counter % 2 == 0 { lo } else { hi }]),
                    DataIdMode::Nibble { .. } => d.update(&[lo, 0x00]),
                }
                d.update(before);
                d.update(after);
                d.finalize() ^ 0xFF
            }
            Self::Profile2 { ref data_ids, .. } => {
                let mut d = H2F.digest();
                d.update(before);
                d.update(after);
                d.update(&[data_ids[(counter & 0x0F) as usize]]);
                d.finalize()
            }
            Self::Custom {
                ref params,
                over_id,
                ..
            } => {
                let id = msg.id.to_le_bytes();
                let id: &[u8] = if over_id { &id } else { &[] };
                params.over(&[id, before, after])
            }
        }
    }

    /// Checks, once at set-up, that the protection fits `msg`: its signals
    /// exist, the CRC fills exactly one whole payload byte, the counter has
    /// at most 8 bits (at least 4 for the 4-bit profiles), a Nibble-mode
    /// signal has 4, none of them share bits, and a custom polynomial has its
    /// x^0 term.
    pub fn validate(&self, msg: &MessageCodec) -> Result<(), ProtectionError> {
        let Some((ci, crci)) = self.signals() else {
            return Ok(());
        };
        let protection = self.name();
        let signal = |index: usize| {
            msg.signals.get(index).ok_or(ProtectionError::NoSignal {
                message: msg.name.clone(),
                protection,
                index,
                count: msg.signals.len(),
            })
        };
        let crc = signal(crci)?;
        if crc.whole_byte().is_none_or(|b| b >= msg.size) {
            return Err(ProtectionError::CrcNotAByte {
                message: msg.name.clone(),
                signal: crc.name.clone(),
                size: msg.size,
            });
        }
        let counter = signal(ci)?;
        let bits = counter.width();
        if bits > 8 {
            return Err(ProtectionError::CounterTooWide {
                message: msg.name.clone(),
                signal: counter.name.clone(),
                bits,
            });
        }
        if !matches!(self, Self::Custom { .. }) && bits < 4 {
            return Err(ProtectionError::CounterTooNarrow {
                message: msg.name.clone(),
                signal: counter.name.clone(),
                protection,
                bits,
            });
        }
        let mut ours = vec![crci, ci];
        if let Self::Profile1 {
            mode: DataIdMode::Nibble { nibble },
            ..
        } = *self
        {
            let n = signal(nibble)?;
            if n.width() != 4 {
                return Err(ProtectionError::NibbleNotFourBits {
                    message: msg.name.clone(),
                    signal: n.name.clone(),
                    bits: n.width(),
                });
            }
            ours.push(nibble);
        }
        // Each signal's bits, to find two that share any.
        let footprint = |i: usize| {
            let mut d = vec![0u8; msg.size];
            msg.signals[i].put_raw(&mut d, u64::MAX);
            d
        };
        for (k, &a) in ours.iter().enumerate() {
            for &b in &ours[..k] {
                let shared = footprint(a)
                    .iter()
                    .zip(footprint(b))
                    .any(|(x, y)| x & y != 0);
                if shared {
                    return Err(ProtectionError::Overlap {
                        message: msg.name.clone(),
                        signal: msg.signals[a].name.clone(),
                        other: msg.signals[b].name.clone(),
                    });
                }
            }
        }
        if let Self::Custom { params, .. } = self {
            if params.poly & 1 == 0 {
                return Err(ProtectionError::EvenPolynomial {
                    message: msg.name.clone(),
                    signal: crc.name.clone(),
                    poly: params.poly,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::codec::Database;

    /// Test messages: AUTOSAR's usual layout (CRC in byte 0, counter in the
    /// low nibble of byte 1, a Nibble-mode nibble in its high nibble), a
    /// Motorola one with the CRC last and an 8-bit counter, and layouts that
    /// must be refused.
    const DBC: &str = r#"VERSION ""


NS_ :

BS_:

BU_: TX RX


BO_ 291 E2E_Intel: 8 TX
 SG_ Crc : 0|8@1+ (1,0) [0|255] "" RX
 SG_ Counter : 8|4@1+ (1,0) [0|15] "" RX
 SG_ IdNibble : 12|4@1+ (1,0) [0|15] "" RX
 SG_ Value : 16|16@1+ (1,0) [0|65535] "" RX

BO_ 1110 E2E_Motorola: 8 TX
 SG_ Value : 7|16@0+ (1,0) [0|65535] "" RX
 SG_ Counter3 : 34|3@1+ (1,0) [0|7] "" RX
 SG_ Counter : 55|8@0+ (1,0) [0|255] "" RX
 SG_ Crc : 63|8@0+ (1,0) [0|255] "" RX

BO_ 1 E2E_Bad: 8 TX
 SG_ CrcSeven : 0|7@1+ (1,0) [0|127] "" RX
 SG_ CrcStraddle : 12|8@1+ (1,0) [0|255] "" RX
 SG_ Wide : 20|9@1+ (1,0) [0|511] "" RX
 SG_ Narrow : 32|3@1+ (1,0) [0|7] "" RX
 SG_ Crc : 56|8@1+ (1,0) [0|255] "" RX
 SG_ InCrc : 60|4@1+ (1,0) [0|15] "" RX
 SG_ Counter : 36|4@1+ (1,0) [0|15] "" RX
"#;

    fn db() -> Database {
        Database::parse(std::path::Path::new("test.dbc"), DBC).unwrap()
    }

    fn intel() -> MessageCodec {
        db().message("E2E_Intel").unwrap().clone()
    }

    fn motorola() -> MessageCodec {
        db().message("E2E_Motorola").unwrap().clone()
    }

    const J1850_PARAMS: CrcParams = CrcParams {
        poly: 0x1D,
        init: 0xFF,
        refin: false,
        refout: false,
        xorout: 0xFF,
    };

    /// CRC-8/MAXIM-DOW's parameters: a reflected one.
    const MAXIM_PARAMS: CrcParams = CrcParams {
        poly: 0x31,
        init: 0x00,
        refin: true,
        refout: true,
        xorout: 0x00,
    };

    fn p1(mode: DataIdMode) -> Protection {
        Protection::Profile1 {
            counter: 1,
            crc: 0,
            data_id: 0x0123,
            mode,
        }
    }

    fn p2(data_ids: [u8; 16]) -> Protection {
        Protection::Profile2 {
            counter: 1,
            crc: 0,
            data_ids,
        }
    }

    fn range16() -> [u8; 16] {
        std::array::from_fn(|i| i as u8)
    }

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    #[test]
    fn crc_library_check_values() {
        // AUTOSAR CP "Specification of CRC Routines" (SWS_CRCLibrary, R20-11),
        // the test results of the 8-bit SAE J1850 CRC and of the 8-bit 0x2F
        // polynomial (8H2F) CRC. The same values are in the C tests of
        // torsko/autosar-e2e (crclib/test/test_data.h) and come out of the
        // Python package autosar-e2e's e2e.crc.calculate_crc8 and
        // calculate_crc8_h2f.
        let table: [(&[u8], u8, u8); 7] = [
            (&[0x00, 0x00, 0x00, 0x00], 0x59, 0x12),
            (&[0xF2, 0x01, 0x83], 0x37, 0xC2),
            (&[0x0F, 0xAA, 0x00, 0x55], 0x79, 0xC6),
            (&[0x00, 0xFF, 0x55, 0x11], 0xB8, 0x77),
            (
                &[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF],
                0xCB,
                0x11,
            ),
            (&[0x92, 0x6B, 0x55], 0x8C, 0x33),
            (&[0xFF, 0xFF, 0xFF, 0xFF], 0x74, 0x6C),
        ];
        for (data, j1850, h2f) in table {
            assert_eq!(J1850.checksum(data), j1850, "J1850 of {data:02X?}");
            assert_eq!(H2F.checksum(data), h2f, "8H2F of {data:02X?}");
            assert_eq!(
                J1850_PARAMS.checksum(data),
                j1850,
                "custom J1850 of {data:02X?}"
            );
        }
        // The CRC catalogue's check values over "123456789": CRC-8/SAE-J1850
        // 0x4B, CRC-8/AUTOSAR (8H2F) 0xDF.
        assert_eq!(J1850.checksum(b"123456789"), 0x4B);
        assert_eq!(H2F.checksum(b"123456789"), 0xDF);
    }

    #[test]
    fn custom_params_give_the_catalogue_check_values() {
        // Every width-8 algorithm of the CRC catalogue (crc-catalog), reflected
        // or not, with and without init and final XOR: its published check
        // value over "123456789" from our (poly, refin, refout) entries.
        let catalogue = [
            crc::CRC_8_AUTOSAR,
            crc::CRC_8_BLUETOOTH,
            crc::CRC_8_CDMA2000,
            crc::CRC_8_DARC,
            crc::CRC_8_DVB_S2,
            crc::CRC_8_GSM_A,
            crc::CRC_8_GSM_B,
            crc::CRC_8_HITAG,
            crc::CRC_8_I_432_1,
            crc::CRC_8_I_CODE,
            crc::CRC_8_LTE,
            crc::CRC_8_MAXIM_DOW,
            crc::CRC_8_MIFARE_MAD,
            crc::CRC_8_NRSC_5,
            crc::CRC_8_OPENSAFETY,
            crc::CRC_8_ROHC,
            crc::CRC_8_SAE_J1850,
            crc::CRC_8_SMBUS,
            crc::CRC_8_TECH_3250,
            crc::CRC_8_WCDMA,
        ];
        for a in catalogue {
            let p = CrcParams {
                poly: a.poly,
                init: a.init,
                refin: a.refin,
                refout: a.refout,
                xorout: a.xorout,
            };
            assert_eq!(p.checksum(b"123456789"), a.check, "{a:?}");
        }
    }

    #[test]
    fn custom_j1850_over_the_id_is_the_skyloop_scheme() {
        let m = intel();
        let sky = Protection::Skyloop { counter: 1, crc: 0 };
        let custom = Protection::Custom {
            counter: 1,
            crc: 0,
            params: J1850_PARAMS,
            over_id: true,
        };
        for c in 0..16u8 {
            let mut a = [0u8, 0, 0x12, 0x34, 0x56, 0x78, 0x9A, 0xBC];
            let mut b = a;
            sky.protect(&m, &mut a, c);
            custom.protect(&m, &mut b, c);
            assert_eq!(a, b);
            assert_eq!(a[0], e2e::crc8(m.id, &a, 0), "what e2e::crc8 gives");
            assert_eq!(a[1] & 0x0F, c);
        }
    }

    #[test]
    fn profile1_and_profile2_match_the_packages_own_tests() {
        // The expected payloads of autosar-e2e's test suite (test/test_p01.py,
        // test/test_p02.py of the package's repository): data ID 0x123 over 8
        // zero bytes, CRC in byte 0, counter in the low nibble of byte 1.
        let m = intel();
        let nibble = DataIdMode::Nibble { nibble: 2 };
        let cases = [
            (DataIdMode::Both, 0, "cc00000000000000"),
            (DataIdMode::Both, 1, "9101000000000000"),
            (DataIdMode::Alternating, 0, "ce00000000000000"),
            (DataIdMode::Alternating, 1, "0201000000000000"),
            (DataIdMode::Low, 0, "ce00000000000000"),
            (DataIdMode::Low, 1, "9301000000000000"),
            (nibble, 0, "2a10000000000000"),
            (nibble, 1, "7711000000000000"),
        ];
        for (mode, c, want) in cases {
            let mut d = [0u8; 8];
            p1(mode).protect(&m, &mut d, c);
            assert_eq!(d.to_vec(), hex(want), "{mode:?} counter {c}");
        }
        let mut d = [0u8; 8];
        p2([0; 16]).protect(&m, &mut d, 1);
        assert_eq!(d.to_vec(), hex("4501000000000000"));
        let mut d: [u8; 8] = std::array::from_fn(|i| i as u8);
        p2(range16()).protect(&m, &mut d, 2);
        assert_eq!(d.to_vec(), hex("bc02020304050607"));
        let mut d: [u8; 8] = std::array::from_fn(|i| i as u8);
        p2(range16()).protect(&m, &mut d, 1);
        assert_eq!(d.to_vec(), hex("6101020304050607"));
    }

    /// Protects payloads with the reference package autosar-e2e (PyPI,
    /// `import e2e`, version 1; e2e.p01.e2e_p01_protect and
    /// e2e.p02.e2e_p02_protect at their default offsets: CRC in byte 0, counter
    /// in the low nibble of byte 1, data ID nibble in the high nibble of byte
    /// 1), the counter set in byte 1 and `increment_counter=False`. Prints one
    /// line per case: profile, mode or data ID list, data ID, counter,
    /// payload in, payload out.
    const REFERENCE: &str = r#"
import e2e
payloads = [bytes(8), bytes(range(8)), bytes.fromhex("a5f00f5aff0180c3"), bytes([0xFF] * 8)]
modes = {
    "both": e2e.p01.E2E_P01_DATAID_BOTH,
    "alt": e2e.p01.E2E_P01_DATAID_ALT,
    "low": e2e.p01.E2E_P01_DATAID_LOW,
    "nibble": e2e.p01.E2E_P01_DATAID_NIBBLE,
}
for name, mode in modes.items():
    for data_id in (0x0123, 0xBEEF, 0x00FF, 0x0F00):
        for p in payloads:
            for c in range(15):
                d = bytearray(p)
                d[1] = (d[1] & 0xF0) | c
                e2e.p01.e2e_p01_protect(d, data_id, data_id_mode=mode, increment_counter=False)
                print("p01", name, "%04x" % data_id, c, p.hex(), d.hex())
lists = [bytes(range(16)), bytes(16), bytes((37 * i + 11) & 0xFF for i in range(16))]
for ids in lists:
    for p in payloads:
        for c in range(16):
            d = bytearray(p)
            d[1] = (d[1] & 0xF0) | c
            e2e.p02.e2e_p02_protect(d, ids, increment_counter=False)
            print("p02", ids.hex(), "0000", c, p.hex(), d.hex())
"#;

    #[test]
    fn profile1_and_profile2_match_the_autosar_e2e_package() {
        let ci = std::env::var("CI").is_ok_and(|v| v == "true");
        let probe = std::process::Command::new("python3")
            .args(["-c", "import e2e, e2e.p01, e2e.p02"])
            .output();
        if !probe.as_ref().is_ok_and(|o| o.status.success()) {
            let why = match &probe {
                Err(e) => format!("python3: {e}"),
                Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
            };
            assert!(
                !ci,
                "CI needs python3 with autosar-e2e (pip install autosar-e2e): {why}"
            );
            eprintln!("skipped: no python3 with autosar-e2e (pip install autosar-e2e): {why}");
            return;
        }
        let out = std::process::Command::new("python3")
            .args(["-c", REFERENCE])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let m = intel();
        let mut cases = 0;
        for line in String::from_utf8(out.stdout).unwrap().lines() {
            let f: Vec<&str> = line.split(' ').collect();
            let [profile, which, data_id, c, input, want] = f[..] else {
                panic!("reference line {line:?}");
            };
            let data_id = u16::from_str_radix(data_id, 16).unwrap();
            let c: u8 = c.parse().unwrap();
            let prot = match (profile, which) {
                ("p01", mode) => Protection::Profile1 {
                    counter: 1,
                    crc: 0,
                    data_id,
                    mode: match mode {
                        "both" => DataIdMode::Both,
                        "alt" => DataIdMode::Alternating,
                        "low" => DataIdMode::Low,
                        "nibble" => DataIdMode::Nibble { nibble: 2 },
                        _ => panic!("mode {mode}"),
                    },
                },
                ("p02", ids) => p2(hex(ids).try_into().unwrap()),
                _ => panic!("profile {profile}"),
            };
            let mut d = hex(input);
            prot.protect(&m, &mut d, c);
            assert_eq!(d, hex(want), "{line}");
            let got = prot.check(&m, &hex(want));
            assert_eq!(
                got,
                Checked {
                    crc_ok: true,
                    counter: c
                },
                "{line}"
            );
            cases += 1;
        }
        assert_eq!(
            cases,
            4 * 4 * 4 * 15 + 3 * 4 * 16,
            "every reference case ran"
        );
    }

    #[test]
    fn every_single_bit_flip_is_caught() {
        let (mi, mm) = (intel(), motorola());
        let ids: [u8; 16] = std::array::from_fn(|i| (37 * i + 11) as u8);
        let custom = |params, over_id, counter, crc| Protection::Custom {
            counter,
            crc,
            params,
            over_id,
        };
        let cases = [
            (Protection::Skyloop { counter: 1, crc: 0 }, &mi),
            (p1(DataIdMode::Both), &mi),
            (p1(DataIdMode::Low), &mi),
            (p1(DataIdMode::Alternating), &mi),
            (p1(DataIdMode::Nibble { nibble: 2 }), &mi),
            (p2(range16()), &mi),
            (p2(ids), &mi),
            (custom(J1850_PARAMS, true, 1, 0), &mi),
            (custom(MAXIM_PARAMS, false, 1, 0), &mi),
            (custom(J1850_PARAMS, true, 2, 3), &mm),
            (custom(MAXIM_PARAMS, true, 1, 3), &mm),
        ];
        let payloads = [
            [0u8; 8],
            [0xFF; 8],
            [0xA5, 0xF0, 0x0F, 0x5A, 0xFF, 0x01, 0x80, 0xC3],
        ];
        for (prot, m) in &cases {
            prot.validate(m).unwrap();
            let modulus = prot.counter_modulus(m);
            for p in payloads {
                for c in 0..modulus {
                    let mut d = p;
                    prot.protect(m, &mut d, c as u8);
                    let good = prot.check(m, &d);
                    assert!(good.crc_ok, "{prot:?} counter {c}");
                    assert_eq!(good.counter as u16, c);
                    for bit in 0..64 {
                        let mut f = d;
                        f[bit / 8] ^= 1 << (bit % 8);
                        assert!(
                            !prot.check(m, &f).crc_ok,
                            "{prot:?} counter {c}: bit {bit} flipped in {d:02X?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn profile1_counts_0_to_14_and_never_sends_15() {
        let m = intel();
        let prot = p1(DataIdMode::Alternating);
        assert_eq!(prot.counter_modulus(&m), 15);
        let mut seq = Sequence::default();
        let mut c = 0u8;
        let mut sent = Vec::new();
        for i in 0..40 {
            let mut d = [0u8, 0, 1, 2, 3, 4, 5, 6];
            prot.protect(&m, &mut d, c);
            let want = if i == 0 {
                Reception::First
            } else {
                Reception::Ok
            };
            assert_eq!(prot.receive(&m, &d, &mut seq), want, "message {i}");
            sent.push(d[1] & 0x0F);
            c = prot.next_counter(&m, c);
        }
        assert!(!sent.contains(&15));
        assert_eq!(&sent[13..17], &[13, 14, 0, 1], "14 -> 0");
        // 15 handed in is reduced to 0; 15 on the wire is refused.
        let mut d = [0u8; 8];
        prot.protect(&m, &mut d, 15);
        assert_eq!(d[1] & 0x0F, 0);
        d[1] |= 0x0F;
        let crc = prot.crc_of(&m, &d, 0, 15);
        d[0] = crc;
        assert_eq!(
            prot.check(&m, &d),
            Checked {
                crc_ok: false,
                counter: 15
            },
            "a counter of 15 is refused even with its CRC right"
        );
        assert_eq!(prot.receive(&m, &d, &mut seq), Reception::Corrupt);
    }

    #[test]
    fn repeats_and_gaps_with_modulus_15_and_16() {
        let mut s = Sequence::default();
        assert_eq!(s.check_mod(13, 15), Reception::First);
        assert_eq!(s.check_mod(14, 15), Reception::Ok);
        assert_eq!(s.check_mod(0, 15), Reception::Ok, "14 -> 0 under 15");
        assert_eq!(s.check_mod(0, 15), Reception::Repeated);
        assert_eq!(s.check_mod(3, 15), Reception::Lost(2));
        assert_eq!(
            s.check_mod(2, 15),
            Reception::Lost(13),
            "a step back is a long gap"
        );
        let mut s = Sequence::default();
        assert_eq!(s.check_mod(14, 15), Reception::First);
        assert_eq!(
            s.check_mod(1, 15),
            Reception::Lost(1),
            "14 -> 1 skips only 0"
        );

        let mut s = Sequence::default();
        assert_eq!(s.check_mod(14, 16), Reception::First);
        assert_eq!(s.check_mod(15, 16), Reception::Ok);
        assert_eq!(s.check_mod(0, 16), Reception::Ok, "15 -> 0 under 16");
        assert_eq!(s.check_mod(0, 16), Reception::Repeated);
        assert_eq!(
            s.check_mod(1, 16),
            Reception::Ok,
            "a repeat does not move it"
        );
        assert_eq!(s.check_mod(5, 16), Reception::Lost(3));
        assert_eq!(s.check_mod(4, 16), Reception::Lost(14));
        let mut s = Sequence::default();
        assert_eq!(s.check_mod(14, 16), Reception::First);
        assert_eq!(
            s.check_mod(1, 16),
            Reception::Lost(2),
            "14 -> 1 skips 15 and 0"
        );

        let mut s = Sequence::default();
        assert_eq!(s.check_mod(255, 256), Reception::First);
        assert_eq!(s.check_mod(0, 256), Reception::Ok);
        assert_eq!(s.check_mod(200, 256), Reception::Lost(199));

        let mut s = Sequence::default();
        assert_eq!(s.check_mod(0, 1), Reception::First);
        assert_eq!(
            s.check_mod(0, 1),
            Reception::Ok,
            "no counter, nothing to judge"
        );
    }

    #[test]
    fn check_mod_16_is_check() {
        for start in 0..16u8 {
            for next in 0..16u8 {
                for third in 0..16u8 {
                    let (mut a, mut b) = (Sequence::default(), Sequence::default());
                    for c in [start, next, third] {
                        assert_eq!(a.check(c), b.check_mod(c, 16), "{start} {next} {third}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_custom_counter_takes_its_signals_width() {
        let m = motorola();
        let eight = Protection::Custom {
            counter: 2,
            crc: 3,
            params: J1850_PARAMS,
            over_id: false,
        };
        let three = Protection::Custom {
            counter: 1,
            crc: 3,
            params: MAXIM_PARAMS,
            over_id: false,
        };
        assert_eq!(eight.counter_modulus(&m), 256);
        assert_eq!(three.counter_modulus(&m), 8);
        assert_eq!(eight.next_counter(&m, 255), 0);
        assert_eq!(three.next_counter(&m, 7), 0);
        let mut d = [0u8; 8];
        eight.protect(&m, &mut d, 200);
        assert_eq!(d[6], 200, "the Motorola counter fills byte 6");
        assert_eq!(d[7], J1850_PARAMS.checksum(&d[..7]), "the CRC is byte 7");
        let mut seq = Sequence::default();
        for (c, want) in [
            (254, Reception::First),
            (255, Reception::Ok),
            (0, Reception::Ok),
        ] {
            eight.protect(&m, &mut d, c);
            assert_eq!(eight.receive(&m, &d, &mut seq), want);
        }
    }

    #[test]
    fn none_passes_everything() {
        let m = intel();
        let mut d = [7u8; 8];
        Protection::None.protect(&m, &mut d, 3);
        assert_eq!(d, [7; 8], "nothing written");
        assert_eq!(
            Protection::None.check(&m, &d),
            Checked {
                crc_ok: true,
                counter: 0
            }
        );
        let mut seq = Sequence::default();
        assert_eq!(Protection::None.receive(&m, &d, &mut seq), Reception::First);
        assert_eq!(Protection::None.receive(&m, &d, &mut seq), Reception::Ok);
        assert_eq!(Protection::None.validate(&m).ok(), Some(()));
    }

    #[test]
    fn a_wrong_data_id_or_nibble_is_caught() {
        let m = intel();
        let mut d = [0u8, 0, 1, 2, 3, 4, 5, 6];
        let nibble = DataIdMode::Nibble { nibble: 2 };
        p1(nibble).protect(&m, &mut d, 4);
        assert_eq!(d[1] >> 4, 0x1, "the high byte's low nibble of 0x0123");
        let other = Protection::Profile1 {
            counter: 1,
            crc: 0,
            data_id: 0x0223,
            mode: nibble,
        };
        assert!(!other.check(&m, &d).crc_ok, "only the nibble differs");
        let other = Protection::Profile1 {
            counter: 1,
            crc: 0,
            data_id: 0x0124,
            mode: DataIdMode::Both,
        };
        p1(DataIdMode::Both).protect(&m, &mut d, 4);
        assert!(!other.check(&m, &d).crc_ok);
        p2(range16()).protect(&m, &mut d, 4);
        let mut ids = range16();
        ids[4] ^= 0x80;
        assert!(!p2(ids).check(&m, &d).crc_ok, "the data ID of counter 4");
        ids = range16();
        ids[5] ^= 0x80;
        assert!(
            p2(ids).check(&m, &d).crc_ok,
            "another counter's data ID is not used"
        );
    }

    #[test]
    fn whole_byte_is_where_put_raw_writes() {
        let db = db();
        for m in &db.messages {
            for s in &m.signals {
                let mut d = vec![0u8; m.size];
                s.put_raw(&mut d, u64::MAX);
                let full: Vec<usize> = (0..m.size).filter(|&i| d[i] == 0xFF).collect();
                let alone = full.len() == 1 && d.iter().filter(|&&b| b != 0).count() == 1;
                let want = if alone { Some(full[0]) } else { None };
                assert_eq!(s.whole_byte(), want, "{} {}", m.name, s.name);
                assert_eq!(s.width(), d.iter().map(|b| b.count_ones()).sum::<u32>());
            }
        }
    }

    #[test]
    fn validate_names_the_message_and_the_signal() {
        let db = db();
        let bad = db.message("E2E_Bad").unwrap();
        let sig = |n| bad.signal(n).unwrap();
        let sky = |counter, crc| Protection::Skyloop { counter, crc };
        let text = |p: Protection| p.validate(bad).unwrap_err().to_string();

        let e = text(sky(sig("Counter"), sig("CrcSeven")));
        assert!(
            e.contains("E2E_Bad") && e.contains("CrcSeven") && e.contains("whole byte"),
            "{e}"
        );
        let e = text(sky(sig("Counter"), sig("CrcStraddle")));
        assert!(e.contains("CrcStraddle") && e.contains("whole byte"), "{e}");
        let e = text(sky(sig("Wide"), sig("Crc")));
        assert!(e.contains("Wide") && e.contains("9 bits"), "{e}");
        let e = text(sky(sig("Narrow"), sig("Crc")));
        assert!(
            e.contains("Narrow") && e.contains("skyloop") && e.contains("3"),
            "{e}"
        );
        let e = text(sky(sig("InCrc"), sig("Crc")));
        assert!(
            e.contains("InCrc") && e.contains("shares") && e.contains("Crc"),
            "{e}"
        );
        let e = text(sky(99, sig("Crc")));
        assert!(e.contains("E2E_Bad") && e.contains("99"), "{e}");
        let e = text(Protection::Profile1 {
            counter: sig("Counter"),
            crc: sig("Crc"),
            data_id: 1,
            mode: DataIdMode::Nibble {
                nibble: sig("Narrow"),
            },
        });
        assert!(e.contains("Narrow") && e.contains("nibble"), "{e}");
        let e = text(Protection::Custom {
            counter: sig("Counter"),
            crc: sig("Crc"),
            params: CrcParams {
                poly: 0x1C,
                ..J1850_PARAMS
            },
            over_id: false,
        });
        assert!(e.contains("Crc") && e.contains("0x1c"), "{e}");

        // A custom counter may be narrow; the good layouts pass.
        let narrow = Protection::Custom {
            counter: sig("Narrow"),
            crc: sig("Crc"),
            params: MAXIM_PARAMS,
            over_id: true,
        };
        narrow.validate(bad).unwrap();
        p1(DataIdMode::Nibble { nibble: 2 })
            .validate(&intel())
            .unwrap();
        p2(range16()).validate(&intel()).unwrap();
    }

    #[test]
    fn names() {
        let names: Vec<&str> = [
            Protection::None,
            Protection::Skyloop { counter: 0, crc: 0 },
            p1(DataIdMode::Both),
            p2([0; 16]),
            Protection::Custom {
                counter: 0,
                crc: 0,
                params: J1850_PARAMS,
                over_id: false,
            },
        ]
        .iter()
        .map(Protection::name)
        .collect();
        assert_eq!(names, ["none", "skyloop", "profile1", "profile2", "custom"]);
    }
}

//! The can-utils log format, as `candump -L` writes it and `canplayer` replays
//! it: one line a frame,
//!
//! ```text
//! (1436509052.249713) vcan0 044#2A366C2BBA
//! (1436509052.249900) vcan0 123##1112233
//! ```
//!
//! the time of day in seconds and microseconds (`%010lu.%06lu`), the
//! interface, then the frame: an 11-bit id as three upper-case hex digits,
//! `#` and the payload in upper-case hex for classic CAN; `##`, a flag nibble
//! and the payload for CAN FD. The flag nibble is written 1 (bit rate switch),
//! as skyloop's FD frames are sent.

use std::fmt::Write as _;

use crate::record::CanFrameRecord;

/// The flag nibble of a CAN FD frame: `CANFD_BRS`.
const FD_FLAGS: u8 = 0x1;

/// The highest 11-bit identifier.
const MAX_STANDARD_ID: u16 = 0x7FF;

/// The log line of frame `f` on interface `iface`, without its line end;
/// None for an id that is not an 11-bit one (the socket reads an extended
/// frame's id as `u16::MAX`, so its id is not known).
pub fn line(f: &CanFrameRecord, iface: &str) -> Option<String> {
    let mut s = String::with_capacity(40 + iface.len() + 2 * f.len as usize);
    write_line(&mut s, f, iface).then_some(s)
}

/// Appends [`line()`] of `f` to `out`; false (and nothing appended) where [`line()`] is None.
pub fn write_line(out: &mut String, f: &CanFrameRecord, iface: &str) -> bool {
    if f.id > MAX_STANDARD_ID {
        return false;
    }
    let secs = f.wall_ns / 1_000_000_000;
    let micros = f.wall_ns % 1_000_000_000 / 1_000;
    // Writing into a String cannot fail.
    let _ = write!(out, "({secs:010}.{micros:06}) {iface} {:03X}#", f.id);
    if f.fd {
        let _ = write!(out, "#{FD_FLAGS:X}");
    }
    for b in f.payload() {
        let _ = write!(out, "{b:02X}");
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(wall_ns: u64, id: u16, payload: &[u8], fd: bool) -> CanFrameRecord {
        CanFrameRecord::new(7, wall_ns, id, payload, fd, false)
    }

    #[test]
    fn classic_and_fd_lines_are_candump_log_lines() {
        // The example of can-utils' own log files.
        let f = frame(
            1_436_509_052_249_713_000,
            0x044,
            &[0x2A, 0x36, 0x6C, 0x2B, 0xBA],
            false,
        );
        assert_eq!(
            line(&f, "vcan0").unwrap(),
            "(1436509052.249713) vcan0 044#2A366C2BBA"
        );
        // Eight bytes, an id of three digits, microseconds truncated as the kernel's timeval.
        let f = frame(
            1_436_509_052_650_004_999,
            0x236,
            &[0xC3, 0x40, 0x6B, 0x09, 0xF4, 0xC8, 0x80, 0x36],
            false,
        );
        assert_eq!(
            line(&f, "vcan0").unwrap(),
            "(1436509052.650004) vcan0 236#C3406B09F4C88036"
        );
        // Seconds padded to ten digits; an empty payload.
        let f = frame(1_000_001_000, 0x7FF, &[], false);
        assert_eq!(line(&f, "can1").unwrap(), "(0000000001.000001) can1 7FF#");
        // CAN FD: `##`, the flag nibble (BRS), the payload.
        let f = frame(1_700_000_000_000_100_000, 0x123, &[0x11, 0x22, 0x33], true);
        assert_eq!(
            line(&f, "vcan0").unwrap(),
            "(1700000000.000100) vcan0 123##1112233"
        );
        let payload: Vec<u8> = (0..64).collect();
        let f = frame(1_700_000_000_000_000_000, 0x010, &payload, true);
        let hex: String = payload.iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(
            line(&f, "vcan0").unwrap(),
            format!("(1700000000.000000) vcan0 010##1{hex}")
        );
    }

    #[test]
    fn an_id_that_is_not_11_bit_gives_no_line() {
        let f = frame(1, u16::MAX, &[1], false);
        assert_eq!(line(&f, "vcan0"), None);
        let mut s = String::from("x");
        assert!(!write_line(&mut s, &f, "vcan0"));
        assert_eq!(s, "x");
    }
}

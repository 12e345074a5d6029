//! XCP's packet identifiers, error codes and the Ethernet framing (ASAM MCD-1
//! XCP, part 2 for the protocol layer, part 3 for XCP on Ethernet).
//!
//! On Ethernet every XCP packet travels behind a 4-byte header: `LEN`, the
//! packet's length, and `CTR`, the sender's message counter, both 16-bit
//! little-endian. A UDP datagram may hold several such messages.

/// The command codes skyloop's slave answers, by their names in the standard.
pub mod cmd {
    #![allow(missing_docs)]
    pub const CONNECT: u8 = 0xFF;
    pub const DISCONNECT: u8 = 0xFE;
    pub const GET_STATUS: u8 = 0xFD;
    pub const SYNCH: u8 = 0xFC;
    pub const GET_COMM_MODE_INFO: u8 = 0xFB;
    pub const GET_ID: u8 = 0xFA;
    pub const SET_MTA: u8 = 0xF6;
    pub const UPLOAD: u8 = 0xF5;
    pub const SHORT_UPLOAD: u8 = 0xF4;
    pub const DOWNLOAD: u8 = 0xF0;
    pub const SHORT_DOWNLOAD: u8 = 0xED;
    pub const CLEAR_DAQ_LIST: u8 = 0xE3;
    pub const SET_DAQ_PTR: u8 = 0xE2;
    pub const WRITE_DAQ: u8 = 0xE1;
    pub const SET_DAQ_LIST_MODE: u8 = 0xE0;
    pub const START_STOP_DAQ_LIST: u8 = 0xDE;
    pub const START_STOP_SYNCH: u8 = 0xDD;
    pub const GET_DAQ_CLOCK: u8 = 0xDC;
    pub const GET_DAQ_PROCESSOR_INFO: u8 = 0xDA;
    pub const GET_DAQ_RESOLUTION_INFO: u8 = 0xD9;
    pub const GET_DAQ_EVENT_INFO: u8 = 0xD7;
    pub const FREE_DAQ: u8 = 0xD6;
    pub const ALLOC_DAQ: u8 = 0xD5;
    pub const ALLOC_ODT: u8 = 0xD4;
    pub const ALLOC_ODT_ENTRY: u8 = 0xD3;
}

/// A positive response's packet identifier.
pub const RES: u8 = 0xFF;
/// An error packet's identifier.
pub const ERR: u8 = 0xFE;

/// The error codes skyloop's slave sends, as the standard numbers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum XcpError {
    /// The answer to SYNCH.
    CmdSynch = 0x00,
    /// Another master holds the session.
    CmdBusy = 0x10,
    /// The DAQ lists run: the command is refused until they stop.
    DaqActive = 0x11,
    /// A command the slave does not know.
    CmdUnknown = 0x20,
    /// Too short, or a parameter the command does not take.
    CmdSyntax = 0x21,
    /// A value outside its range (a calibration outside its bounds, too).
    OutOfRange = 0x22,
    /// Memory that takes no writes.
    WriteProtected = 0x23,
    /// An address the slave does not map.
    AccessDenied = 0x24,
    /// A mode the slave does not support.
    ModeNotValid = 0x27,
    /// The commands came in an order the standard forbids.
    Sequence = 0x29,
    /// The DAQ configuration is not valid.
    DaqConfig = 0x2A,
    /// Not enough room for the DAQ lists asked for.
    MemoryOverflow = 0x30,
    /// A resource is used up for now: the run's calibrations, here.
    ResourceTemporaryNotAccessible = 0x33,
}

/// The Ethernet header's size.
pub const HEADER: usize = 4;

/// Appends one framed message (`LEN`, `CTR`, packet) to `out`.
pub fn frame(out: &mut Vec<u8>, ctr: u16, packet: &[u8]) {
    out.extend_from_slice(&(packet.len() as u16).to_le_bytes());
    out.extend_from_slice(&ctr.to_le_bytes());
    out.extend_from_slice(packet);
}

/// The messages of one datagram: each packet with its counter; `None` for a
/// datagram whose lengths do not add up (the whole of it is ignored, as the
/// standard asks of a slave).
pub fn unframe(datagram: &[u8]) -> Option<Vec<(u16, &[u8])>> {
    let mut rest = datagram;
    let mut packets = Vec::new();
    while !rest.is_empty() {
        if rest.len() < HEADER {
            return None;
        }
        let len = u16::from_le_bytes([rest[0], rest[1]]) as usize;
        let ctr = u16::from_le_bytes([rest[2], rest[3]]);
        if len == 0 || rest.len() < HEADER + len {
            return None;
        }
        packets.push((ctr, &rest[HEADER..HEADER + len]));
        rest = &rest[HEADER + len..];
    }
    Some(packets)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_connect_over_ethernet_is_framed_as_the_standard_shows() {
        // XCP on Ethernet's example: CONNECT (normal mode) with LEN 2, CTR 0.
        let mut out = Vec::new();
        frame(&mut out, 0, &[0xFF, 0x00]);
        assert_eq!(out, [0x02, 0x00, 0x00, 0x00, 0xFF, 0x00]);
        assert_eq!(unframe(&out).unwrap(), vec![(0, &[0xFF, 0x00][..])]);
    }

    #[test]
    fn several_messages_share_a_datagram_and_a_short_one_is_refused() {
        let d = [
            0x01, 0x00, 0x05, 0x00, 0xFD, 0x02, 0x00, 0x06, 0x00, 0xFA, 0x01,
        ];
        assert_eq!(
            unframe(&d).unwrap(),
            vec![(5, &[0xFD][..]), (6, &[0xFA, 0x01][..])]
        );
        assert!(unframe(&d[..10]).is_none());
        assert!(unframe(&[0x00, 0x00, 0x00, 0x00]).is_none());
    }
}

//! The XCP slave's protocol layer: one table row per command, each with the
//! packet length it needs and the function that answers it.
//!
//! It knows nothing of sockets or of skyloop's signals: commands come in as
//! packets, answers go out as packets, and memory is whatever [`Memory`]
//! maps. Multi-byte fields are little-endian (the slave says "Intel" in
//! CONNECT); addresses are byte-granular. Until CONNECT the slave answers
//! nothing else, as the standard asks; once connected, a command it does not
//! know gets ERR_CMD_UNKNOWN and a short one ERR_CMD_SYNTAX, never silence.

use super::daq::{Daq, MAX_ENTRY_BYTES, MAX_LISTS};
use super::packet::{cmd, XcpError, ERR, RES};

/// What the slave reads and writes at an (extension, address).
pub trait Memory {
    /// Whether `len` bytes at `address` can be read.
    fn readable(&self, ext: u8, address: u32, len: usize) -> bool;
    /// Reads `out.len()` bytes at `address`.
    fn read(&self, ext: u8, address: u32, out: &mut [u8]) -> Result<(), XcpError>;
    /// Writes `data` at `address`: a calibration, checked by the memory.
    fn write(&mut self, ext: u8, address: u32, data: &[u8]) -> Result<(), XcpError>;
}

/// One event channel, as GET_DAQ_EVENT_INFO describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct EventChannel {
    /// Its name.
    pub name: String,
    /// Its cycle, in `unit`s (0: not cyclic).
    pub cycle: u8,
    /// The standard's time unit code (3: 1 us, 6: 1 ms).
    pub unit: u8,
}

/// What GET_ID and GET_DAQ_EVENT_INFO tell.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Identity {
    /// GET_ID type 0, ASCII text.
    pub text: String,
    /// GET_ID type 1, the A2L's name without path or extension (type 2 adds `.a2l`).
    pub a2l_name: String,
    /// GET_ID type 4, the A2L itself, to upload.
    pub a2l: Vec<u8>,
    /// The event channels.
    pub events: Vec<EventChannel>,
}

/// The largest command and response (bytes).
pub const MAX_CTO: u8 = 0xFF;

/// Where the memory transfer address points: into [`Memory`], or into bytes
/// the slave serves itself (an identification, an event's name).
#[derive(Debug, Clone)]
enum Mta {
    Memory { ext: u8, address: u32 },
    Bytes { bytes: Vec<u8>, at: usize },
}

/// One XCP session.
#[derive(Debug, Clone)]
pub struct Slave {
    connected: bool,
    mta: Mta,
    /// Its DAQ lists.
    pub daq: Daq,
    identity: Identity,
    max_dto: u16,
    /// GET_DAQ_CLOCK's answer, in timestamp ticks: set by whoever drives the events.
    pub clock: u32,
}

type Handler = fn(&mut Slave, &[u8], &mut dyn Memory, &mut Vec<u8>) -> Result<(), XcpError>;

/// A row of the command table: the code, the least packet length, the answer.
struct Command {
    code: u8,
    len: usize,
    run: Handler,
}

const COMMANDS: &[Command] = &[
    Command {
        code: cmd::CONNECT,
        len: 2,
        run: Slave::connect,
    },
    Command {
        code: cmd::DISCONNECT,
        len: 1,
        run: Slave::disconnect,
    },
    Command {
        code: cmd::GET_STATUS,
        len: 1,
        run: Slave::get_status,
    },
    Command {
        code: cmd::SYNCH,
        len: 1,
        run: |_, _, _, _| Err(XcpError::CmdSynch),
    },
    Command {
        code: cmd::GET_COMM_MODE_INFO,
        len: 1,
        run: Slave::get_comm_mode_info,
    },
    Command {
        code: cmd::GET_ID,
        len: 2,
        run: Slave::get_id,
    },
    Command {
        code: cmd::SET_MTA,
        len: 8,
        run: Slave::set_mta,
    },
    Command {
        code: cmd::UPLOAD,
        len: 2,
        run: Slave::upload,
    },
    Command {
        code: cmd::SHORT_UPLOAD,
        len: 8,
        run: Slave::short_upload,
    },
    Command {
        code: cmd::DOWNLOAD,
        len: 2,
        run: Slave::download,
    },
    Command {
        code: cmd::SHORT_DOWNLOAD,
        len: 8,
        run: Slave::short_download,
    },
    Command {
        code: cmd::CLEAR_DAQ_LIST,
        len: 4,
        run: |_, _, _, _| Ok(()),
    },
    Command {
        code: cmd::SET_DAQ_PTR,
        len: 6,
        run: |s, p, _, _| s.daq.set_ptr(word(p, 2), p[4], p[5]),
    },
    Command {
        code: cmd::WRITE_DAQ,
        len: 8,
        run: |s, p, m, _| s.daq.write(p[1], p[2], p[3], dword(p, 4), m),
    },
    Command {
        code: cmd::SET_DAQ_LIST_MODE,
        len: 8,
        run: Slave::set_daq_list_mode,
    },
    Command {
        code: cmd::START_STOP_DAQ_LIST,
        len: 4,
        run: Slave::start_stop_daq_list,
    },
    Command {
        code: cmd::START_STOP_SYNCH,
        len: 2,
        run: |s, p, _, _| s.daq.start_stop_synch(p[1]),
    },
    Command {
        code: cmd::GET_DAQ_CLOCK,
        len: 1,
        run: Slave::get_daq_clock,
    },
    Command {
        code: cmd::GET_DAQ_PROCESSOR_INFO,
        len: 1,
        run: Slave::get_daq_processor_info,
    },
    Command {
        code: cmd::GET_DAQ_RESOLUTION_INFO,
        len: 1,
        run: Slave::get_daq_resolution_info,
    },
    Command {
        code: cmd::GET_DAQ_EVENT_INFO,
        len: 4,
        run: Slave::get_daq_event_info,
    },
    Command {
        code: cmd::FREE_DAQ,
        len: 1,
        run: |s, _, _, _| {
            s.daq.free();
            Ok(())
        },
    },
    Command {
        code: cmd::ALLOC_DAQ,
        len: 4,
        run: |s, p, _, _| s.daq.alloc_lists(word(p, 2)),
    },
    Command {
        code: cmd::ALLOC_ODT,
        len: 5,
        run: |s, p, _, _| s.daq.alloc_odts(word(p, 2), p[4]),
    },
    Command {
        code: cmd::ALLOC_ODT_ENTRY,
        len: 6,
        run: |s, p, _, _| s.daq.alloc_entries(word(p, 2), p[4], p[5]),
    },
];

fn word(p: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([p[at], p[at + 1]])
}

fn dword(p: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([p[at], p[at + 1], p[at + 2], p[at + 3]])
}

impl Slave {
    /// A slave not yet connected, telling `identity`, sending DTOs of at most `max_dto` bytes.
    pub fn new(identity: Identity, max_dto: u16) -> Self {
        Slave {
            connected: false,
            mta: Mta::Memory { ext: 0, address: 0 },
            daq: Daq::new(max_dto as usize),
            identity,
            max_dto,
            clock: 0,
        }
    }

    /// Whether a master is connected.
    pub fn connected(&self) -> bool {
        self.connected
    }

    /// Answers one command packet into `res` (cleared first); false where
    /// no answer goes back (anything but CONNECT before CONNECT).
    pub fn handle(&mut self, packet: &[u8], mem: &mut dyn Memory, res: &mut Vec<u8>) -> bool {
        res.clear();
        let Some(&code) = packet.first() else {
            return false;
        };
        if !self.connected && code != cmd::CONNECT {
            return false;
        }
        res.push(RES);
        let outcome = match COMMANDS.iter().find(|c| c.code == code) {
            None => Err(XcpError::CmdUnknown),
            Some(c) if packet.len() < c.len => Err(XcpError::CmdSyntax),
            Some(c) => (c.run)(self, packet, mem, res),
        };
        if let Err(e) = outcome {
            res.clear();
            res.extend_from_slice(&[ERR, e as u8]);
        }
        true
    }

    fn connect(&mut self, p: &[u8], _: &mut dyn Memory, res: &mut Vec<u8>) -> Result<(), XcpError> {
        if p[1] > 1 {
            return Err(XcpError::OutOfRange);
        }
        if !self.connected {
            // A new session starts with no DAQ lists.
            self.daq.free();
        }
        self.connected = true;
        // Resources CAL/PAG and DAQ; Intel byte order, byte granularity, GET_COMM_MODE_INFO offered.
        res.extend_from_slice(&[0x05, 0x80, MAX_CTO]);
        res.extend_from_slice(&self.max_dto.to_le_bytes());
        res.extend_from_slice(&[0x01, 0x01]);
        Ok(())
    }

    fn disconnect(
        &mut self,
        _: &[u8],
        _: &mut dyn Memory,
        _: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        self.connected = false;
        self.daq.free();
        Ok(())
    }

    fn get_status(
        &mut self,
        _: &[u8],
        _: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        let running = if self.daq.running() { 0x40 } else { 0 };
        // Session status, no resource protected, reserved, session configuration id 0.
        res.extend_from_slice(&[running, 0x00, 0x00, 0x00, 0x00]);
        Ok(())
    }

    fn get_comm_mode_info(
        &mut self,
        _: &[u8],
        _: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        // No master block mode, no interleaving; driver version 1.0.
        res.extend_from_slice(&[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x10]);
        Ok(())
    }

    fn get_id(&mut self, p: &[u8], _: &mut dyn Memory, res: &mut Vec<u8>) -> Result<(), XcpError> {
        let id = &self.identity;
        let bytes = match p[1] {
            0 => id.text.clone().into_bytes(),
            1 => id.a2l_name.clone().into_bytes(),
            2 => format!("{}.a2l", id.a2l_name).into_bytes(),
            4 => id.a2l.clone(),
            // A type the slave has nothing for: length 0, as the standard says.
            _ => Vec::new(),
        };
        // Mode 0: the identification is uploaded from the MTA.
        res.extend_from_slice(&[0x00, 0x00, 0x00]);
        res.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
        self.mta = Mta::Bytes { bytes, at: 0 };
        Ok(())
    }

    fn set_mta(&mut self, p: &[u8], _: &mut dyn Memory, _: &mut Vec<u8>) -> Result<(), XcpError> {
        self.mta = Mta::Memory {
            ext: p[3],
            address: dword(p, 4),
        };
        Ok(())
    }

    fn read_mta(&mut self, n: usize, mem: &dyn Memory, res: &mut Vec<u8>) -> Result<(), XcpError> {
        let at = res.len();
        match &mut self.mta {
            Mta::Memory { ext, address } => {
                res.resize(at + n, 0);
                mem.read(*ext, *address, &mut res[at..])?;
                *address = address.wrapping_add(n as u32);
            }
            Mta::Bytes { bytes, at: from } => {
                let end = from
                    .checked_add(n)
                    .filter(|&e| e <= bytes.len())
                    .ok_or(XcpError::OutOfRange)?;
                res.extend_from_slice(&bytes[*from..end]);
                *from = end;
            }
        }
        Ok(())
    }

    fn upload(
        &mut self,
        p: &[u8],
        mem: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        let n = p[1] as usize;
        // No slave block mode: an upload fits one response.
        if n == 0 || n > MAX_CTO as usize - 1 {
            return Err(XcpError::OutOfRange);
        }
        self.read_mta(n, mem, res)
    }

    fn short_upload(
        &mut self,
        p: &[u8],
        mem: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        self.mta = Mta::Memory {
            ext: p[3],
            address: dword(p, 4),
        };
        self.upload(p, mem, res)
    }

    fn write_mta(&mut self, data: &[u8], mem: &mut dyn Memory) -> Result<(), XcpError> {
        match &mut self.mta {
            Mta::Memory { ext, address } => {
                mem.write(*ext, *address, data)?;
                *address = address.wrapping_add(data.len() as u32);
                Ok(())
            }
            Mta::Bytes { .. } => Err(XcpError::WriteProtected),
        }
    }

    fn download(
        &mut self,
        p: &[u8],
        mem: &mut dyn Memory,
        _: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        let n = p[1] as usize;
        if n == 0 || n > MAX_CTO as usize - 2 {
            return Err(XcpError::OutOfRange);
        }
        let data = p.get(2..2 + n).ok_or(XcpError::CmdSyntax)?;
        self.write_mta(data, mem)
    }

    fn short_download(
        &mut self,
        p: &[u8],
        mem: &mut dyn Memory,
        _: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        let n = p[1] as usize;
        if n == 0 || n > MAX_CTO as usize - 8 {
            return Err(XcpError::OutOfRange);
        }
        let data = p.get(8..8 + n).ok_or(XcpError::CmdSyntax)?;
        self.mta = Mta::Memory {
            ext: p[3],
            address: dword(p, 4),
        };
        self.write_mta(data, mem)
    }

    fn set_daq_list_mode(
        &mut self,
        p: &[u8],
        _: &mut dyn Memory,
        _: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        let events = self.identity.events.len() as u16;
        self.daq
            .set_mode(p[1], word(p, 2), word(p, 4), p[6], events)
    }

    fn start_stop_daq_list(
        &mut self,
        p: &[u8],
        _: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        let first_pid = self.daq.start_stop_list(p[1], word(p, 2))?;
        res.push(first_pid);
        Ok(())
    }

    fn get_daq_clock(
        &mut self,
        _: &[u8],
        _: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        res.extend_from_slice(&[0x00, 0x00, 0x00]);
        res.extend_from_slice(&self.clock.to_le_bytes());
        Ok(())
    }

    fn get_daq_processor_info(
        &mut self,
        _: &[u8],
        _: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        // Dynamic configuration, prescaler and timestamps supported; no
        // resume, bit-wise STIM, PID_OFF or overload indication.
        res.push(0x13);
        res.extend_from_slice(&MAX_LISTS.to_le_bytes());
        res.extend_from_slice(&(self.identity.events.len() as u16).to_le_bytes());
        // MIN_DAQ 0 (no predefined lists); key byte: absolute ODT numbers, free address extensions.
        res.extend_from_slice(&[0x00, 0x00]);
        Ok(())
    }

    fn get_daq_resolution_info(
        &mut self,
        _: &[u8],
        _: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        // Byte granularity for DAQ and STIM; a 4-byte timestamp of 1 us ticks, not fixed.
        res.extend_from_slice(&[0x01, MAX_ENTRY_BYTES, 0x01, 0x00, 0x34]);
        res.extend_from_slice(&1u16.to_le_bytes());
        Ok(())
    }

    fn get_daq_event_info(
        &mut self,
        p: &[u8],
        _: &mut dyn Memory,
        res: &mut Vec<u8>,
    ) -> Result<(), XcpError> {
        let e = self
            .identity
            .events
            .get(word(p, 2) as usize)
            .ok_or(XcpError::OutOfRange)?;
        // DAQ direction; one list may take it, or all (0xFF); priority 0.
        res.extend_from_slice(&[
            0x04,
            0xFF,
            e.name.len().min(255) as u8,
            e.cycle,
            e.unit,
            0x00,
        ]);
        self.mta = Mta::Bytes {
            bytes: e.name.as_bytes().to_vec(),
            at: 0,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::xcp::packet::XcpError;

    /// 256 bytes at 0x1000 (ext 0) that read as their offsets; 0x1080.. takes writes of
    /// one byte below 0x80.
    struct Bytes([u8; 256]);

    impl Memory for Bytes {
        fn readable(&self, ext: u8, address: u32, len: usize) -> bool {
            ext == 0 && address >= 0x1000 && address as usize + len <= 0x1100
        }
        fn read(&self, ext: u8, address: u32, out: &mut [u8]) -> Result<(), XcpError> {
            if !self.readable(ext, address, out.len()) {
                return Err(XcpError::AccessDenied);
            }
            let at = (address - 0x1000) as usize;
            out.copy_from_slice(&self.0[at..at + out.len()]);
            Ok(())
        }
        fn write(&mut self, _: u8, address: u32, data: &[u8]) -> Result<(), XcpError> {
            if !(0x1080..0x1100).contains(&address) || data.len() != 1 {
                return Err(XcpError::WriteProtected);
            }
            if data[0] >= 0x80 {
                return Err(XcpError::OutOfRange);
            }
            self.0[(address - 0x1000) as usize] = data[0];
            Ok(())
        }
    }

    fn slave() -> (Slave, Bytes) {
        let identity = Identity {
            text: "skyloop".into(),
            a2l_name: "ride".into(),
            a2l: b"ASAP2_VERSION 1 71".to_vec(),
            events: vec![EventChannel {
                name: "plant_1ms".into(),
                cycle: 1,
                unit: 6,
            }],
        };
        let mut b = [0u8; 256];
        for (i, x) in b.iter_mut().enumerate() {
            *x = i as u8;
        }
        (Slave::new(identity, 1024), Bytes(b))
    }

    fn ask(s: &mut Slave, m: &mut Bytes, packet: &[u8]) -> Vec<u8> {
        let mut res = Vec::new();
        assert!(s.handle(packet, m, &mut res), "no answer to {packet:02X?}");
        res
    }

    #[test]
    fn connect_status_and_disconnect_answer_as_the_standard_lays_them_out() {
        let (mut s, mut m) = slave();
        let mut res = Vec::new();
        // Before CONNECT, nothing is answered.
        assert!(!s.handle(&[0xFD], &mut m, &mut res));
        // CONNECT normal mode: RES, resource (CAL/PAG, DAQ), comm mode basic
        // (Intel, byte granularity, optional info), MAX_CTO, MAX_DTO (word),
        // protocol and transport layer versions.
        assert_eq!(
            ask(&mut s, &mut m, &[0xFF, 0x00]),
            [0xFF, 0x05, 0x80, 0xFF, 0x00, 0x04, 0x01, 0x01]
        );
        assert_eq!(
            ask(&mut s, &mut m, &[0xFD]),
            [0xFF, 0x00, 0x00, 0x00, 0x00, 0x00]
        );
        assert_eq!(
            ask(&mut s, &mut m, &[0xFB]),
            [0xFF, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x10]
        );
        // SYNCH is answered by the error ERR_CMD_SYNCH.
        assert_eq!(ask(&mut s, &mut m, &[0xFC]), [0xFE, 0x00]);
        assert_eq!(ask(&mut s, &mut m, &[0xFE]), [0xFF]);
        assert!(!s.handle(&[0xFD], &mut m, &mut res));
    }

    #[test]
    fn unknown_and_short_commands_get_error_packets() {
        let (mut s, mut m) = slave();
        ask(&mut s, &mut m, &[0xFF, 0x00]);
        // BUILD_CHECKSUM and PROGRAM_START are not served.
        assert_eq!(
            ask(&mut s, &mut m, &[0xF3, 0, 0, 0, 0x10, 0, 0, 0]),
            [0xFE, 0x20]
        );
        assert_eq!(ask(&mut s, &mut m, &[0xD2, 0]), [0xFE, 0x20]);
        // SET_MTA without its address.
        assert_eq!(ask(&mut s, &mut m, &[0xF6, 0x00, 0x00]), [0xFE, 0x21]);
    }

    #[test]
    fn get_id_is_uploaded_from_the_mta() {
        let (mut s, mut m) = slave();
        ask(&mut s, &mut m, &[0xFF, 0x00]);
        // GET_ID type 1: mode 0 (upload), reserved word, length dword.
        assert_eq!(
            ask(&mut s, &mut m, &[0xFA, 0x01]),
            [0xFF, 0x00, 0x00, 0x00, 0x04, 0x00, 0x00, 0x00]
        );
        assert_eq!(
            ask(&mut s, &mut m, &[0xF5, 0x04]),
            [0xFF, b'r', b'i', b'd', b'e']
        );
        assert_eq!(
            ask(&mut s, &mut m, &[0xF5, 0x01]),
            [0xFE, XcpError::OutOfRange as u8]
        );
        assert_eq!(ask(&mut s, &mut m, &[0xFA, 0x04])[4], 18);
        assert_eq!(&ask(&mut s, &mut m, &[0xF5, 0x05])[1..], b"ASAP2");
        assert_eq!(&ask(&mut s, &mut m, &[0xF5, 0x08])[1..], b"_VERSION");
    }

    #[test]
    fn set_mta_upload_and_short_upload_read_memory_and_move_on() {
        let (mut s, mut m) = slave();
        ask(&mut s, &mut m, &[0xFF, 0x00]);
        // SET_MTA to 0x00001010, extension 0.
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xF6, 0x00, 0x00, 0x00, 0x10, 0x10, 0x00, 0x00]
            ),
            [0xFF]
        );
        assert_eq!(ask(&mut s, &mut m, &[0xF5, 0x03]), [0xFF, 0x10, 0x11, 0x12]);
        assert_eq!(ask(&mut s, &mut m, &[0xF5, 0x02]), [0xFF, 0x13, 0x14]);
        // SHORT_UPLOAD 4 bytes at 0x000010FC.
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xF4, 0x04, 0x00, 0x00, 0xFC, 0x10, 0x00, 0x00]
            ),
            [0xFF, 0xFC, 0xFD, 0xFE, 0xFF]
        );
        // Past the end of the map, and another address extension.
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xF4, 0x04, 0x00, 0x00, 0xFE, 0x10, 0x00, 0x00]
            ),
            [0xFE, 0x24]
        );
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xF4, 0x01, 0x00, 0x01, 0x00, 0x10, 0x00, 0x00]
            ),
            [0xFE, 0x24]
        );
    }

    #[test]
    fn download_writes_what_the_memory_takes_and_refuses_the_rest() {
        let (mut s, mut m) = slave();
        ask(&mut s, &mut m, &[0xFF, 0x00]);
        ask(
            &mut s,
            &mut m,
            &[0xF6, 0x00, 0x00, 0x00, 0x80, 0x10, 0x00, 0x00],
        );
        assert_eq!(ask(&mut s, &mut m, &[0xF0, 0x01, 0x42]), [0xFF]);
        assert_eq!(m.0[0x80], 0x42);
        // The MTA moved on to 0x1081; an out-of-range value there is refused.
        assert_eq!(ask(&mut s, &mut m, &[0xF0, 0x01, 0x90]), [0xFE, 0x22]);
        assert_eq!(m.0[0x81], 0x81);
        // SHORT_DOWNLOAD into read-only memory.
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xED, 0x01, 0x00, 0x00, 0x00, 0x10, 0x00, 0x00, 0x01]
            ),
            [0xFE, 0x23]
        );
        // DOWNLOAD that says more bytes than it holds.
        assert_eq!(ask(&mut s, &mut m, &[0xF0, 0x04, 0x01]), [0xFE, 0x21]);
    }

    /// The sequence a master sends to measure: one list of two ODTs on event 0, with timestamps.
    fn program_daq(s: &mut Slave, m: &mut Bytes) {
        let steps: &[(&[u8], &[u8])] = &[
            (
                &[0xFF, 0x00],
                &[0xFF, 0x05, 0x80, 0xFF, 0x00, 0x04, 0x01, 0x01],
            ),
            // GET_DAQ_PROCESSOR_INFO: dynamic, prescaler, timestamps; MAX_DAQ 64, one event, MIN_DAQ 0, key byte 0.
            (&[0xDA], &[0xFF, 0x13, 0x40, 0x00, 0x01, 0x00, 0x00, 0x00]),
            // GET_DAQ_RESOLUTION_INFO: granularity 1, entries up to 255 bytes, 4-byte 1 us timestamps, 1 tick.
            (&[0xD9], &[0xFF, 0x01, 0xFF, 0x01, 0x00, 0x34, 0x01, 0x00]),
            (&[0xD6], &[0xFF]),
            (&[0xD5, 0x00, 0x01, 0x00], &[0xFF]),
            (&[0xD4, 0x00, 0x00, 0x00, 0x02], &[0xFF]),
            (&[0xD3, 0x00, 0x00, 0x00, 0x00, 0x02], &[0xFF]),
            (&[0xD3, 0x00, 0x00, 0x00, 0x01, 0x01], &[0xFF]),
            (&[0xE2, 0x00, 0x00, 0x00, 0x00, 0x00], &[0xFF]),
            (&[0xE1, 0xFF, 0x02, 0x00, 0x00, 0x10, 0x00, 0x00], &[0xFF]),
            (&[0xE1, 0xFF, 0x01, 0x00, 0x20, 0x10, 0x00, 0x00], &[0xFF]),
            (&[0xE2, 0x00, 0x00, 0x00, 0x01, 0x00], &[0xFF]),
            (&[0xE1, 0xFF, 0x04, 0x00, 0xF0, 0x10, 0x00, 0x00], &[0xFF]),
            // SET_DAQ_LIST_MODE: timestamps, list 0, event 0, prescaler 1, priority 0.
            (&[0xE0, 0x10, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00], &[0xFF]),
            // START_STOP_DAQ_LIST select list 0: its first PID is 0.
            (&[0xDE, 0x02, 0x00, 0x00], &[0xFF, 0x00]),
            (&[0xDD, 0x01], &[0xFF]),
        ];
        for (cmd, want) in steps {
            assert_eq!(ask(s, m, cmd), *want, "answer to {cmd:02X?}");
        }
    }

    #[test]
    fn a_daq_list_sends_its_odts_on_its_event() {
        let (mut s, mut m) = slave();
        program_daq(&mut s, &mut m);
        assert_eq!(ask(&mut s, &mut m, &[0xFD])[1], 0x40, "DAQ running");
        let mut dtos = Vec::new();
        let mut scratch = Vec::new();
        s.daq
            .sample(1, 7, &m, &mut scratch, &mut |d| dtos.push(d.to_vec()));
        assert!(dtos.is_empty(), "another event");
        s.daq.sample(0, 0x01020304, &m, &mut scratch, &mut |d| {
            dtos.push(d.to_vec())
        });
        assert_eq!(
            dtos,
            vec![
                vec![0x00, 0x04, 0x03, 0x02, 0x01, 0x00, 0x01, 0x20],
                vec![0x01, 0xF0, 0xF1, 0xF2, 0xF3]
            ]
        );
        // Programming while running is refused; START_STOP_SYNCH stop all ends it.
        assert_eq!(
            ask(&mut s, &mut m, &[0xE2, 0x00, 0x00, 0x00, 0x00, 0x00]),
            [0xFE, 0x11]
        );
        assert_eq!(ask(&mut s, &mut m, &[0xDD, 0x00]), [0xFF]);
        dtos.clear();
        s.daq
            .sample(0, 1, &m, &mut scratch, &mut |d| dtos.push(d.to_vec()));
        assert!(dtos.is_empty());
    }

    #[test]
    fn daq_programming_out_of_order_or_out_of_the_map_is_refused() {
        let (mut s, mut m) = slave();
        ask(&mut s, &mut m, &[0xFF, 0x00]);
        // ALLOC_ODT before ALLOC_DAQ.
        assert_eq!(
            ask(&mut s, &mut m, &[0xD4, 0x00, 0x00, 0x00, 0x02]),
            [0xFE, 0x29]
        );
        ask(&mut s, &mut m, &[0xD5, 0x00, 0x01, 0x00]);
        ask(&mut s, &mut m, &[0xD4, 0x00, 0x00, 0x00, 0x01]);
        ask(&mut s, &mut m, &[0xD3, 0x00, 0x00, 0x00, 0x00, 0x01]);
        // ALLOC_DAQ again without FREE_DAQ.
        assert_eq!(ask(&mut s, &mut m, &[0xD5, 0x00, 0x01, 0x00]), [0xFE, 0x29]);
        ask(&mut s, &mut m, &[0xE2, 0x00, 0x00, 0x00, 0x00, 0x00]);
        // An entry outside the map, then a bit-wise one.
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xE1, 0xFF, 0x04, 0x00, 0x00, 0x20, 0x00, 0x00]
            ),
            [0xFE, 0x24]
        );
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xE1, 0x03, 0x01, 0x00, 0x00, 0x10, 0x00, 0x00]
            ),
            [0xFE, 0x22]
        );
        // Starting a list whose entry was never written; an event that does not exist.
        assert_eq!(ask(&mut s, &mut m, &[0xDE, 0x01, 0x00, 0x00]), [0xFE, 0x2A]);
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xE0, 0x00, 0x00, 0x00, 0x05, 0x00, 0x01, 0x00]
            ),
            [0xFE, 0x22]
        );
        // STIM is not supported.
        assert_eq!(
            ask(
                &mut s,
                &mut m,
                &[0xE0, 0x02, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00]
            ),
            [0xFE, 0x27]
        );
    }

    #[test]
    fn event_info_names_the_event() {
        let (mut s, mut m) = slave();
        ask(&mut s, &mut m, &[0xFF, 0x00]);
        assert_eq!(
            ask(&mut s, &mut m, &[0xD7, 0x00, 0x00, 0x00]),
            [0xFF, 0x04, 0xFF, 9, 1, 6, 0]
        );
        assert_eq!(&ask(&mut s, &mut m, &[0xF5, 9])[1..], b"plant_1ms");
        assert_eq!(ask(&mut s, &mut m, &[0xD7, 0x00, 0x01, 0x00]), [0xFE, 0x22]);
    }

    proptest::proptest! {
        /// Whatever a master sends, the slave answers with a response or an
        /// error packet (or, before CONNECT, nothing), and never panics; DAQ
        /// then samples whatever was programmed.
        #[test]
        fn any_packets_get_an_answer_and_never_a_panic(packets in proptest::collection::vec(proptest::collection::vec(proptest::prelude::any::<u8>(), 0..12), 1..60)) {
            let (mut s, mut m) = slave();
            let mut res = Vec::new();
            for (i, p) in packets.iter().enumerate() {
                // Connected half the time, so that every command is reached.
                if i % 2 == 0 {
                    s.handle(&[0xFF, 0x00], &mut m, &mut res);
                }
                if s.handle(p, &mut m, &mut res) {
                    proptest::prop_assert!(res[0] == 0xFF || (res[0] == 0xFE && res.len() == 2), "{:02X?} -> {:02X?}", p, res);
                    proptest::prop_assert!(res.len() <= MAX_CTO as usize);
                }
            }
            let mut scratch = Vec::new();
            s.daq.sample(0, 0, &m, &mut scratch, &mut |d| assert!(d.len() <= 1024));
        }
    }
}

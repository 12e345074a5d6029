//! A raw CAN socket (CAN_RAW with CAN FD frames enabled) on one interface, with
//! kernel receive timestamps, and errors that name the interface.

use std::fmt;
use std::time::SystemTime;

use embedded_can::{Frame as _, StandardId};
use socketcan::{CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, Socket, SocketOptions};

/// Why a CAN interface cannot be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CanError {
    /// The kernel has no SocketCAN (`socket(AF_CAN)` fails with EAFNOSUPPORT).
    NoCanSupport(String),
    /// No such interface.
    NoSuchInterface(String),
    /// The interface exists but is down.
    Down(String),
    /// Not allowed to open it.
    NoPermission(String),
    /// Anything else, with the OS's words.
    Other(String, String),
}

impl fmt::Display for CanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CanError::NoCanSupport(i) => write!(
                f,
                "CAN interface {i}: this kernel has no SocketCAN (socket(AF_CAN) is not supported); load the can and can_raw \
                 modules, or run the command through scripts/vcan-test, which boots a VM with vcan"
            ),
            CanError::NoSuchInterface(i) => write!(
                f,
                "CAN interface {i}: no such interface; for a virtual bus: ip link add dev {i} type vcan && ip link set up {i}"
            ),
            CanError::Down(i) => write!(f, "CAN interface {i}: the interface is down; bring it up: ip link set up {i}"),
            CanError::NoPermission(i) => write!(f, "CAN interface {i}: no permission to open it (run as root or with CAP_NET_RAW)"),
            CanError::Other(i, e) => write!(f, "CAN interface {i}: {e}"),
        }
    }
}

impl std::error::Error for CanError {}

/// An open CAN socket.
pub struct CanPort {
    sock: CanFdSocket,
    iface: String,
}

/// One received frame.
#[derive(Debug, Clone, Copy)]
pub struct Received {
    /// 11-bit id.
    pub id: u16,
    /// Payload (first `len` bytes).
    pub data: [u8; 64],
    /// Payload length.
    pub len: usize,
    /// Whether it came as a CAN FD frame.
    pub fd: bool,
    /// Kernel receive time (ns since the Unix epoch), when the kernel gave one.
    pub kernel_rx_ns: Option<u64>,
}

fn interface_up(iface: &str) -> Option<bool> {
    let flags = std::fs::read_to_string(format!("/sys/class/net/{iface}/flags")).ok()?;
    let v = u32::from_str_radix(flags.trim().trim_start_matches("0x"), 16).ok()?;
    Some(v & libc::IFF_UP as u32 != 0)
}

impl CanPort {
    /// Opens `iface`, non-blocking, with software receive timestamps.
    pub fn open(iface: &str) -> Result<Self, CanError> {
        // SAFETY: a plain socket() probe, closed at once.
        let probe = unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW, libc::CAN_RAW) };
        if probe < 0 {
            let e = std::io::Error::last_os_error();
            return Err(match e.raw_os_error() {
                Some(libc::EAFNOSUPPORT) | Some(libc::EPROTONOSUPPORT) => {
                    CanError::NoCanSupport(iface.into())
                }
                Some(libc::EPERM) | Some(libc::EACCES) => CanError::NoPermission(iface.into()),
                _ => CanError::Other(iface.into(), e.to_string()),
            });
        }
        // SAFETY: probe is a valid descriptor we own.
        unsafe { libc::close(probe) };
        if !std::path::Path::new(&format!("/sys/class/net/{iface}")).exists() {
            return Err(CanError::NoSuchInterface(iface.into()));
        }
        if interface_up(iface) == Some(false) {
            return Err(CanError::Down(iface.into()));
        }
        let sock = CanFdSocket::open(iface).map_err(|e| match e.raw_os_error() {
            Some(libc::ENODEV) => CanError::NoSuchInterface(iface.into()),
            Some(libc::ENETDOWN) => CanError::Down(iface.into()),
            Some(libc::EPERM) | Some(libc::EACCES) => CanError::NoPermission(iface.into()),
            _ => CanError::Other(iface.into(), e.to_string()),
        })?;
        let other = |e: std::io::Error| CanError::Other(iface.into(), e.to_string());
        sock.set_nonblocking(true).map_err(other)?;
        sock.set_timestamping(libc::SOF_TIMESTAMPING_RX_SOFTWARE | libc::SOF_TIMESTAMPING_SOFTWARE)
            .map_err(other)?;
        Ok(CanPort {
            sock,
            iface: iface.into(),
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// Sends a classic frame (`data` up to 8 bytes) or a CAN FD frame.
    #[inline]
    pub fn send(&self, id: u16, data: &[u8], fd: bool) -> std::io::Result<()> {
        let sid = StandardId::new(id)
            .ok_or_else(|| std::io::Error::from(std::io::ErrorKind::InvalidInput))?;
        if fd {
            let f = CanFdFrame::new(sid, data)
                .ok_or_else(|| std::io::Error::from(std::io::ErrorKind::InvalidInput))?;
            self.sock.write_frame(&f)
        } else {
            let f = CanDataFrame::new(sid, data)
                .ok_or_else(|| std::io::Error::from(std::io::ErrorKind::InvalidInput))?;
            self.sock.write_frame(&f)
        }
    }

    /// The next waiting frame, if any (never blocks).
    #[inline]
    pub fn recv(&self) -> Option<Received> {
        let (frame, ts) = self.sock.read_frame_with_timestamps().ok()?;
        let kernel_rx_ns = ts
            .sw
            .or(ts.socket)
            .and_then(|t| t.duration_since(SystemTime::UNIX_EPOCH).ok())
            .map(|d| d.as_nanos() as u64);
        let (id, bytes, fd): (u16, &[u8], bool) = match &frame {
            CanAnyFrame::Normal(f) => (raw_id(f.id()), f.data(), false),
            CanAnyFrame::Fd(f) => (raw_id(f.id()), f.data(), true),
            _ => return None,
        };
        let mut data = [0u8; 64];
        let len = bytes.len().min(64);
        data[..len].copy_from_slice(&bytes[..len]);
        Some(Received {
            id,
            data,
            len,
            fd,
            kernel_rx_ns,
        })
    }
}

fn raw_id(id: embedded_can::Id) -> u16 {
    match id {
        embedded_can::Id::Standard(s) => s.as_raw(),
        embedded_can::Id::Extended(_) => u16::MAX,
    }
}

/// Now on the clock kernel timestamps use (CLOCK_REALTIME, ns).
#[inline]
pub fn realtime_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid timespec to write into.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

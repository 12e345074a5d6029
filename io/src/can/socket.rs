//! A raw CAN socket (CAN_RAW with CAN FD frames enabled) on one interface, with
//! kernel receive timestamps, the kernel's count of the frames its receive
//! queue dropped, and errors that name the interface.
//!
//! A node that stalls (a preempted process on a loaded machine) leaves its
//! frames in the socket's receive queue; once the queue's memory
//! (`SO_RCVBUF`) is full the kernel drops what comes next. The kernel's
//! default, some 200 kB, holds about 55 ms of skyloop's classic-CAN traffic;
//! each port asks for [`RCVBUF_BYTES`] (by `SO_RCVBUFFORCE` where the process
//! may, else `SO_RCVBUF`, which `net.core.rmem_max` caps), and counts the
//! drops the kernel reports with each frame (`SO_RXQ_OVFL`), so that a run
//! says how many frames never reached it.

use std::cell::Cell;
use std::fmt;
use std::os::fd::AsRawFd;

use embedded_can::{Frame as _, StandardId};
use socketcan::{CanDataFrame, CanFdFrame, CanFdSocket, Socket, SocketOptions};

/// The receive-queue memory each port asks for (bytes): about 10 900 classic
/// frames as the kernel accounts them (768 bytes each, measured on vcan), 2 s
/// of skyloop's classic-CAN loop at 1 kHz, where the default holds 55 ms.
pub const RCVBUF_BYTES: i32 = 4 << 20;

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
    /// Frames the receive queue dropped, as the last frame received said.
    dropped: Cell<u32>,
    /// The receive-queue memory the kernel granted (bytes).
    rcvbuf_bytes: usize,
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
        // A larger queue: past the cap without privilege, the cap.
        if sock
            .set_socket_option_int(libc::SOL_SOCKET, libc::SO_RCVBUFFORCE, RCVBUF_BYTES)
            .is_err()
        {
            sock.set_socket_option_int(libc::SOL_SOCKET, libc::SO_RCVBUF, RCVBUF_BYTES)
                .map_err(other)?;
        }
        sock.set_socket_option_int(libc::SOL_SOCKET, libc::SO_RXQ_OVFL, 1)
            .map_err(other)?;
        let rcvbuf_bytes = socket_int(sock.as_raw_fd(), libc::SO_RCVBUF).map_err(other)? as usize;
        Ok(CanPort {
            sock,
            iface: iface.into(),
            dropped: Cell::new(0),
            rcvbuf_bytes,
        })
    }

    /// Frames the kernel dropped from this socket's full receive queue so far
    /// (`SO_RXQ_OVFL`, as the latest frame received reported it).
    #[inline]
    pub fn dropped(&self) -> u64 {
        self.dropped.get() as u64
    }

    /// The receive-queue memory the kernel granted (bytes; it reports twice what
    /// was asked, the other half its own bookkeeping).
    pub fn rcvbuf_bytes(&self) -> usize {
        self.rcvbuf_bytes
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

    /// The next waiting data frame, if any (never blocks); remote and error
    /// frames are passed over.
    #[inline]
    pub fn recv(&self) -> Option<Received> {
        loop {
            let got = recv_raw(self.sock.as_raw_fd())?;
            if let Some(d) = got.dropped {
                self.dropped.set(d);
            }
            if let Some(r) = got.frame {
                return Some(r);
            }
        }
    }
}

/// One `recvmsg` on a CAN_RAW socket: the frame, and the drop count with it.
struct RawReceived {
    /// None for a remote or error frame.
    frame: Option<Received>,
    /// The socket's drop count, when the kernel attached it.
    dropped: Option<u32>,
}

/// A buffer for a `canfd_frame` (72 bytes), aligned as the kernel writes it.
#[repr(C, align(8))]
struct FrameBuf([u8; 72]);

/// Room for `SCM_TIMESTAMPING` (three timespecs) and `SO_RXQ_OVFL` (a u32).
#[repr(C, align(8))]
struct ControlBuf([u8; 128]);

/// Reads one frame with its control messages, without allocating; None when
/// nothing waits (or the read failed).
#[inline]
fn recv_raw(fd: std::os::fd::RawFd) -> Option<RawReceived> {
    let mut buf = FrameBuf([0; 72]);
    let mut ctrl = ControlBuf([0; 128]);
    let mut iov = libc::iovec {
        iov_base: buf.0.as_mut_ptr().cast(),
        iov_len: buf.0.len(),
    };
    // SAFETY: a zeroed msghdr is a valid empty one; its pointers are set below
    // to buffers that outlive the call.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = ctrl.0.as_mut_ptr().cast();
    msg.msg_controllen = ctrl.0.len() as _;
    // SAFETY: fd is an open socket; msg points at live buffers of the lengths given.
    let n = unsafe { libc::recvmsg(fd, &mut msg, libc::MSG_DONTWAIT) };
    if n < 0 {
        return None;
    }
    let (mut sw, mut dropped) = (None, None);
    // SAFETY: the CMSG_* walk stays inside msg_control, as the kernel filled it.
    let mut c = unsafe { libc::CMSG_FIRSTHDR(&msg) };
    while !c.is_null() {
        // SAFETY: c points at a whole cmsghdr inside the control buffer.
        let (level, kind, len) =
            unsafe { ((*c).cmsg_level, (*c).cmsg_type, (*c).cmsg_len as usize) };
        // SAFETY: as above; the payload lengths are checked before each read.
        let data = unsafe { libc::CMSG_DATA(c) };
        let room = |bytes: usize| len >= unsafe { libc::CMSG_LEN(bytes as u32) } as usize;
        if level == libc::SOL_SOCKET {
            if kind == libc::SO_TIMESTAMPING && room(3 * std::mem::size_of::<libc::timespec>()) {
                // SAFETY: a scm_timestamping payload (three timespecs) is there.
                let t = unsafe { std::ptr::read_unaligned(data.cast::<libc::timespec>()) };
                if t.tv_sec != 0 || t.tv_nsec != 0 {
                    sw = Some(t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64);
                }
            } else if kind == libc::SO_RXQ_OVFL && room(4) {
                // SAFETY: a u32 payload is there.
                dropped = Some(unsafe { std::ptr::read_unaligned(data.cast::<u32>()) });
            }
        }
        // SAFETY: msg and c are the header and entry of the walk above.
        c = unsafe { libc::CMSG_NXTHDR(&msg, c) };
    }
    let n = n as usize;
    let can_id = u32::from_ne_bytes(buf.0[0..4].try_into().expect("4 bytes"));
    let fd_frame = n == libc::CANFD_MTU;
    let plain = n == libc::CAN_MTU || fd_frame;
    let frame = (plain && can_id & (libc::CAN_RTR_FLAG | libc::CAN_ERR_FLAG) == 0).then(|| {
        let len = (buf.0[4] as usize).min(if fd_frame { 64 } else { 8 });
        let mut data = [0u8; 64];
        data[..len].copy_from_slice(&buf.0[8..8 + len]);
        Received {
            // An extended id matches no 11-bit codec.
            id: if can_id & libc::CAN_EFF_FLAG != 0 {
                u16::MAX
            } else {
                (can_id & libc::CAN_SFF_MASK) as u16
            },
            data,
            len,
            fd: fd_frame,
            kernel_rx_ns: sw,
        }
    });
    Some(RawReceived { frame, dropped })
}

/// An integer socket option of `fd` at `SOL_SOCKET`.
fn socket_int(fd: std::os::fd::RawFd, name: libc::c_int) -> std::io::Result<libc::c_int> {
    let mut v: libc::c_int = 0;
    let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    // SAFETY: v and len are valid for the kernel to write an int into.
    let r = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            name,
            (&mut v as *mut libc::c_int).cast(),
            &mut len,
        )
    };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(v)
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

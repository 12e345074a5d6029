//! CAN: a round trip over skyloop's DBC frames with E2E against raw CAN_RAW
//! frames of the same sizes, on a SocketCAN interface.

use super::{fail, Result};
use skyloop_io::can::socket::CanPort;
use skyloop_runtime::node::bus::{ControllerCan, FromBus, PlantCan};
use skyloop_schedule::Schedule;

use super::trips::{round_trips, sensor, serve, spawn_echo, Answer, Echo, Pinger};
use super::{EchoKind, Pair, Setup};

pub(super) struct SkyloopCan(PlantCan);

impl Pinger for SkyloopCan {
    fn send(&mut self, k: u64) -> Result<()> {
        self.0.send_sensor(k, &sensor(k));
        Ok(())
    }
    fn poll(&mut self) -> Option<Answer> {
        match self.0.poll()? {
            FromBus::Command(c) => Some(Answer::Trip(c.cycle)),
            FromBus::Bad => Some(Answer::Other(format!(
                "a frame refused by its checks (receiver counted {:?})",
                self.0.counters
            ))),
        }
    }
}

pub(super) struct CanRawPinger {
    port: CanPort,
    frames: usize,
    bytes: usize,
    fd: bool,
}

impl Pinger for CanRawPinger {
    fn send(&mut self, k: u64) -> Result<()> {
        let mut data = [0u8; 64];
        data[..8].copy_from_slice(&k.to_le_bytes());
        for f in 0..self.frames {
            self.port
                .send(0x300 + f as u16, &data[..self.bytes], self.fd)
                .map_err(|e| fail!("CAN_RAW send: {e}"))?;
        }
        Ok(())
    }
    fn poll(&mut self) -> Option<Answer> {
        let r = self.port.recv()?;
        if r.id == 0x380 {
            Some(Answer::Trip(u64::from_le_bytes(
                r.data[..8].try_into().unwrap_or_default(),
            )))
        } else {
            Some(Answer::Other(format!("frame 0x{:x}", r.id)))
        }
    }
}

/// The frames of a round trip: out, their payload (B), and CAN FD.
#[derive(Debug, Clone, Copy)]
pub struct CanShape {
    /// Frames out (one back).
    pub frames: usize,
    /// Payload of each (B).
    pub bytes: usize,
    /// CAN FD frames.
    pub fd: bool,
}

/// The frames of the schedule's layout.
pub fn can_shape(schedule: &Schedule) -> CanShape {
    let fd = schedule.can.layout.is_fd();
    let (frames, bytes) = if fd { (1, 64) } else { (5, 8) };
    CanShape { frames, bytes, fd }
}

/// `n` round trips of skyloop's frames, then as many raw CAN_RAW ones.
pub fn round_trips_can(setup: &Setup, n: u64) -> Result<Pair> {
    let schedule = Schedule::load(&setup.schedule)?;
    let CanShape { frames, bytes, fd } = can_shape(&schedule);
    // skyloop's frames: DBC packing, E2E, the plant's and controller's code paths.
    let mut ours = SkyloopCan(PlantCan::open(&setup.can_iface, &schedule)?);
    let mut echo = spawn_echo(EchoKind::Can, "can", setup)?;
    let o = round_trips("skyloop CAN frames", &mut ours, &mut echo, n, 100)?.stats_us();
    drop(ours);
    let mut raw = CanRawPinger {
        port: CanPort::open(&setup.can_iface)?,
        frames,
        bytes,
        fd,
    };
    let mut echo = spawn_echo(EchoKind::CanRaw, "can", setup)?;
    let r = round_trips("raw CAN_RAW", &mut raw, &mut echo, n, 100)?.stats_us();
    Ok(Pair { ours: o, raw: r })
}

pub(super) struct SkyloopCanEcho(ControllerCan);

impl Echo for SkyloopCanEcho {
    fn answer(&mut self) -> Result<bool> {
        match self.0.poll() {
            Some(f) => {
                self.0.send(f.cycle, &[0.5; 4], 0);
                Ok(true)
            }
            None => Ok(false),
        }
    }
}

pub(super) struct RawCanEcho {
    port: CanPort,
    frames: usize,
    bytes: usize,
    fd: bool,
    seen: usize,
}

impl Echo for RawCanEcho {
    fn answer(&mut self) -> Result<bool> {
        let Some(r) = self.port.recv() else {
            return Ok(false);
        };
        if !(0x300..0x305).contains(&r.id) {
            return Ok(false);
        }
        self.seen += 1;
        if r.id != 0x300 + self.frames as u16 - 1 {
            return Ok(false);
        }
        self.seen = 0;
        let mut reply = [0u8; 64];
        reply[..8].copy_from_slice(&r.data[..8]);
        self.port
            .send(0x380, &reply[..self.bytes], self.fd)
            .map_err(|e| fail!("CAN_RAW send: {e}"))?;
        Ok(true)
    }
}

/// The echo of skyloop's frames.
pub(super) fn echo_skyloop(setup: &Setup) -> Result<()> {
    let schedule = Schedule::load(&setup.schedule)?;
    serve(&mut SkyloopCanEcho(ControllerCan::open(
        &setup.can_iface,
        &schedule,
    )?))
}

/// The echo of raw CAN_RAW frames, laid out as the schedule's frames are.
pub(super) fn echo_raw(setup: &Setup) -> Result<()> {
    let CanShape { frames, bytes, fd } = can_shape(&Schedule::load(&setup.schedule)?);
    serve(&mut RawCanEcho {
        port: CanPort::open(&setup.can_iface)?,
        frames,
        bytes,
        fd,
        seen: 0,
    })
}

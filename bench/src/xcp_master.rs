//! The bench's XCP master: connects to a run's slave (trying until it is
//! up), puts every measurement of the address map on one DAQ list of the
//! 1 ms event, starts it, and counts the DTOs until told to stop.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use skyloop_io::xcp::packet::{cmd, frame, unframe, RES};

use super::{fail, Result};

struct Master {
    sock: UdpSocket,
    ctr: u16,
    buf: Vec<u8>,
}

impl Master {
    /// Sends one command, waits for its answer (DTOs that come first are counted).
    fn ask(&mut self, packet: &[u8], dtos: &AtomicU64) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        frame(&mut out, self.ctr, packet);
        self.ctr = self.ctr.wrapping_add(1);
        self.sock.send(&out).map_err(|e| fail!("xcp master: {e}"))?;
        let until = Instant::now() + Duration::from_secs(2);
        while Instant::now() < until {
            let Ok(n) = self.sock.recv(&mut self.buf) else {
                continue;
            };
            for (_, p) in unframe(&self.buf[..n]).unwrap_or_default() {
                if p[0] >= 0xFC {
                    return if p[0] == RES {
                        Ok(p.to_vec())
                    } else {
                        Err(fail!("xcp master: {:02X?} answered {:02X?}", packet, p))
                    };
                }
                dtos.fetch_add(1, Ordering::Relaxed);
            }
        }
        Err(fail!("xcp master: no answer to {:02X?}", packet))
    }
}

/// Runs a master against the slave on `port` until `stop`, counting DTOs in `dtos`.
pub fn sample(port: u16, stop: &AtomicBool, dtos: &AtomicU64) -> Result<()> {
    let sock = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.connect(("127.0.0.1", port)).map(|_| s))
        .map_err(|e| fail!("xcp master: {e}"))?;
    sock.set_read_timeout(Some(Duration::from_millis(50)))
        .map_err(|e| fail!("xcp master: {e}"))?;
    let mut m = Master {
        sock,
        ctr: 0,
        buf: vec![0; 65536],
    };
    let started = Instant::now();
    loop {
        match m.ask(&[cmd::CONNECT, 0], dtos) {
            Ok(_) => break,
            Err(_)
                if !stop.load(Ordering::Acquire) && started.elapsed() < Duration::from_secs(30) =>
            {
                continue
            }
            Err(e) => return Err(e),
        }
    }
    let signals = skyloop_io::xcp::map::signals();
    m.ask(&[cmd::FREE_DAQ], dtos)?;
    m.ask(&[cmd::ALLOC_DAQ, 0, 1, 0], dtos)?;
    m.ask(&[cmd::ALLOC_ODT, 0, 0, 0, 1], dtos)?;
    m.ask(
        &[cmd::ALLOC_ODT_ENTRY, 0, 0, 0, 0, signals.len() as u8],
        dtos,
    )?;
    m.ask(&[cmd::SET_DAQ_PTR, 0, 0, 0, 0, 0], dtos)?;
    for s in &signals {
        let a = s.address.to_le_bytes();
        m.ask(
            &[
                cmd::WRITE_DAQ,
                0xFF,
                s.kind.size() as u8,
                0,
                a[0],
                a[1],
                a[2],
                a[3],
            ],
            dtos,
        )?;
    }
    // Timestamps, list 0, event 0 (every plant cycle), prescaler 1.
    m.ask(&[cmd::SET_DAQ_LIST_MODE, 0x10, 0, 0, 0, 0, 1, 0], dtos)?;
    m.ask(&[cmd::START_STOP_DAQ_LIST, 2, 0, 0], dtos)?;
    m.ask(&[cmd::START_STOP_SYNCH, 1], dtos)?;
    while !stop.load(Ordering::Acquire) {
        let Ok(n) = m.sock.recv(&mut m.buf) else {
            continue;
        };
        let count =
            unframe(&m.buf[..n]).map_or(0, |ps| ps.iter().filter(|(_, p)| p[0] < 0xFC).count());
        dtos.fetch_add(count as u64, Ordering::Relaxed);
    }
    Ok(())
}

//! The recorder thread's cost of XCP DAQ per cycle: [`Xcp::offer`] of one
//! cycle with the largest DAQ set-up the slave accepts running, against the
//! same offer with the DAQ stopped (the map stored, the take-ups read, no
//! DTO), in short alternating rounds paced at the plant's 1 ms, in this
//! process, with a master on loopback that reads every DTO.
//!
//! Two set-ups, both at the slave's ceiling of
//! [`MAX_TOTAL_ENTRIES`] entries on
//! the every-cycle event:
//! - [`Layout::WideOdts`]: the most bytes and DTOs a cycle may make: every
//!   ODT a session may have ([`MAX_ODTS`]), each nearly a whole DTO;
//! - [`Layout::CalibrationBytes`]: the probe's kind: one-byte entries in the
//!   calibration segment, in as few ODTs as they fit.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use skyloop_io::record::CycleRecord;
use skyloop_io::xcp::daq::{MAX_ENTRIES, MAX_ODTS, MAX_TOTAL_ENTRIES};
use skyloop_io::xcp::map::{signals, Param, CALIBRATION_BASE, MEASUREMENT_BASE};
use skyloop_io::xcp::packet::{cmd, frame, unframe, RES};
use skyloop_io::xcp::server::MAX_DTO;
use skyloop_io::xcp::slave::Identity;
use skyloop_io::xcp::Xcp;
use skyloop_runtime::timing::{Hist, Stats};

use super::{fail, Result};

/// A DAQ set-up at the slave's ceiling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Every ODT a session may have, each entry as large as a DTO lets it be.
    WideOdts,
    /// One-byte entries in the calibration segment, 255 to an ODT.
    CalibrationBytes,
}

impl Layout {
    /// What it is, for the printout.
    pub fn describe(self) -> String {
        let (odts, entries) = self.odts();
        let bytes: usize = entries.iter().map(|e| e.len() * self.entry_bytes()).sum();
        format!(
            "{} entries of {} B in {odts} ODTs ({bytes} B a cycle)",
            MAX_TOTAL_ENTRIES,
            self.entry_bytes()
        )
    }

    fn entry_bytes(self) -> usize {
        match self {
            // A DTO's PID and timestamp, then the ODT's entries.
            Layout::WideOdts => (MAX_DTO as usize - 5) / MAX_TOTAL_ENTRIES.div_ceil(MAX_ODTS),
            Layout::CalibrationBytes => 1,
        }
    }

    /// The ODT count, and each ODT's entries as addresses.
    fn odts(self) -> (usize, Vec<Vec<u32>>) {
        let per_odt: Vec<usize> = match self {
            Layout::WideOdts => (0..MAX_ODTS)
                .map(|j| MAX_TOTAL_ENTRIES * (j + 1) / MAX_ODTS - MAX_TOTAL_ENTRIES * j / MAX_ODTS)
                .collect(),
            Layout::CalibrationBytes => {
                let full = MAX_TOTAL_ENTRIES / MAX_ENTRIES;
                let mut v = vec![MAX_ENTRIES; full];
                v.push(MAX_TOTAL_ENTRIES - full * MAX_ENTRIES);
                v
            }
        };
        let measurement_bytes = signals()
            .iter()
            .map(|s| s.address + s.kind.size() as u32)
            .max()
            .unwrap_or(MEASUREMENT_BASE)
            - MEASUREMENT_BASE;
        let mut k = 0u32;
        let odts = per_odt
            .iter()
            .map(|&n| {
                (0..n)
                    .map(|_| {
                        k += 1;
                        match self {
                            Layout::WideOdts => {
                                MEASUREMENT_BASE + (k * 64) % (measurement_bytes - 255)
                            }
                            Layout::CalibrationBytes => CALIBRATION_BASE + k % (PARAMS as u32 * 8),
                        }
                    })
                    .collect()
            })
            .collect();
        (per_odt.len(), odts)
    }
}

/// Tunables the slave serves in the bench: a calibration segment of 128 bytes.
const PARAMS: usize = 16;

/// One round: the offer's time per cycle with the DAQ running and stopped.
#[derive(Debug, Clone, Copy)]
pub struct CostRound {
    /// With the DAQ (us).
    pub daq: Stats,
    /// Without (us).
    pub none: Stats,
}

/// What [`recorder_cost`] measured of one set-up.
#[derive(Debug, Clone)]
pub struct Cost {
    /// Each round.
    pub rounds: Vec<CostRound>,
    /// Every cycle of every round, with the DAQ and without (us).
    pub daq: Stats,
    /// See `daq`.
    pub none: Stats,
    /// DTOs the slave sent, and those its socket would not take.
    pub dtos: u64,
    /// See `dtos`.
    pub dtos_dropped: u64,
    /// DTOs the master received.
    pub received: u64,
}

/// The master: answers come back through a channel from the thread that
/// reads every datagram, DTOs are counted there.
struct Master {
    sock: UdpSocket,
    to: SocketAddr,
    answers: mpsc::Receiver<Vec<u8>>,
    out: Vec<u8>,
}

impl Master {
    fn ask(&mut self, packet: &[u8]) -> Result<Vec<u8>> {
        self.out.clear();
        frame(&mut self.out, 0, packet);
        self.sock
            .send_to(&self.out, self.to)
            .map_err(|e| fail!("xcp master: {e}"))?;
        let a = self
            .answers
            .recv_timeout(Duration::from_secs(5))
            .map_err(|_| fail!("xcp master: no answer to {packet:02X?}"))?;
        if a[0] != RES {
            return Err(fail!("xcp master: {packet:02X?} answered {a:02X?}"));
        }
        Ok(a)
    }

    fn program(&mut self, layout: Layout) -> Result<()> {
        let (odts, entries) = layout.odts();
        let size = layout.entry_bytes() as u8;
        self.ask(&[cmd::CONNECT, 0])?;
        self.ask(&[cmd::FREE_DAQ])?;
        self.ask(&[cmd::ALLOC_DAQ, 0, 1, 0])?;
        self.ask(&[cmd::ALLOC_ODT, 0, 0, 0, odts as u8])?;
        for (j, e) in entries.iter().enumerate() {
            self.ask(&[cmd::ALLOC_ODT_ENTRY, 0, 0, 0, j as u8, e.len() as u8])?;
        }
        for (j, e) in entries.iter().enumerate() {
            self.ask(&[cmd::SET_DAQ_PTR, 0, 0, 0, j as u8, 0])?;
            for a in e {
                let a = a.to_le_bytes();
                self.ask(&[cmd::WRITE_DAQ, 0xFF, size, 0, a[0], a[1], a[2], a[3]])?;
            }
        }
        // Timestamps, list 0, event 0 (every plant cycle), prescaler 1.
        self.ask(&[cmd::SET_DAQ_LIST_MODE, 0x10, 0, 0, 0, 0, 1, 0])?;
        Ok(())
    }

    fn daq(&mut self, on: bool) -> Result<()> {
        self.ask(&[cmd::START_STOP_DAQ_LIST, on as u8, 0, 0])
            .map(|_| ())
    }
}

/// `rounds` alternating rounds of `cycles` cycles each, with the DAQ of
/// `layout` and without, paced at 1 ms.
pub fn recorder_cost(layout: Layout, rounds: u64, cycles: u64) -> Result<Cost> {
    let params = (0..PARAMS)
        .map(|i| Param {
            name: format!("p{i}"),
            unit: String::new(),
            doc: String::new(),
            min: 0.0,
            max: 1.0,
            switch: false,
            writable: true,
            value: 0.5,
        })
        .collect();
    let socket = UdpSocket::bind("127.0.0.1:0").map_err(|e| fail!("xcp slave: {e}"))?;
    let mut xcp =
        Xcp::start_on(socket, Identity::default(), params, 5, None).map_err(|e| fail!("{e}"))?;
    let to: SocketAddr = xcp.listen().parse().map_err(|e| fail!("xcp slave: {e}"))?;
    let sock = UdpSocket::bind("127.0.0.1:0").map_err(|e| fail!("xcp master: {e}"))?;
    sock.set_read_timeout(Some(Duration::from_millis(50)))
        .map_err(|e| fail!("xcp master: {e}"))?;
    let (tx, answers) = mpsc::channel();
    let stop = Arc::new(AtomicBool::new(false));
    let received = Arc::new(AtomicU64::new(0));
    let reader = {
        let (sock, stop, received) = (
            sock.try_clone().map_err(|e| fail!("xcp master: {e}"))?,
            stop.clone(),
            received.clone(),
        );
        std::thread::spawn(move || {
            let mut buf = vec![0u8; 65536];
            while !stop.load(Ordering::Acquire) {
                let Ok(n) = sock.recv(&mut buf) else {
                    continue;
                };
                for (_, p) in unframe(&buf[..n]).unwrap_or_default() {
                    if p[0] >= 0xFC {
                        let _ = tx.send(p.to_vec());
                    } else {
                        received.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        })
    };
    let mut master = Master {
        sock,
        to,
        answers,
        out: Vec::new(),
    };
    let measured = (|| {
        master.program(layout)?;
        let mut all = [Hist::new(), Hist::new()];
        let mut out = Vec::new();
        let mut cycle = 0u64;
        for _ in 0..rounds {
            let mut round = [Hist::new(), Hist::new()];
            for (i, on) in [true, false].into_iter().enumerate() {
                master.daq(on)?;
                let start = Instant::now();
                for k in 0..cycles {
                    cycle += 1;
                    let mut r = CycleRecord::at(cycle, 0, 0);
                    r.state.time_s = cycle as f64 * 1e-3;
                    let t0 = Instant::now();
                    let _ = xcp.offer(&r);
                    let ns = t0.elapsed().as_nanos() as i64;
                    round[i].record_ns(ns);
                    all[i].record_ns(ns);
                    let next = start + Duration::from_millis(k + 1);
                    std::thread::sleep(next.saturating_duration_since(Instant::now()));
                }
            }
            out.push(CostRound {
                daq: round[0].stats_us(),
                none: round[1].stats_us(),
            });
        }
        Ok::<_, skyloop_runtime::error::RunError>((out, all[0].stats_us(), all[1].stats_us()))
    })();
    // Let the last DTOs arrive before the count is read.
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Release);
    let _ = reader.join();
    let stats = xcp.finish();
    let (rounds, daq, none) = measured?;
    Ok(Cost {
        rounds,
        daq,
        none,
        dtos: stats.dtos,
        dtos_dropped: stats.dtos_dropped,
        received: received.load(Ordering::Acquire),
    })
}

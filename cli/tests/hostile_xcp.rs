//! The XCP probe's cases as whole runs, each with a master in the test over
//! UDP: a flood of calibration writes (issue 28, item 1) and the largest DAQ
//! set-up the slave accepts (item 2). Neither depends on this machine's
//! speed: the bounds are on what the run kept, and a generous one on time.

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::skyloop_command;
use skyloop_io::xcp::daq::{MAX_ENTRIES, MAX_ODTS, MAX_TOTAL_ENTRIES};
use skyloop_io::xcp::map::{Param, MAX_CHANGES, MEASUREMENT_BASE};
use skyloop_io::xcp::packet::{cmd, frame, unframe, RES};
use skyloop_io::xcp::server::MAX_DTO;

/// Runs share two cores: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn schedule() -> PathBuf {
    common::schedules().join("ride_grade_b_80kmh.toml")
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A master: commands one at a time (DTOs that come first are counted), or
/// many in one datagram without waiting.
struct Master {
    sock: UdpSocket,
    to: SocketAddr,
    buf: Vec<u8>,
    dtos: u64,
}

impl Master {
    /// Connects to the slave at `port`, trying while the run starts.
    fn connect(port: u16) -> Master {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        let mut m = Master {
            sock,
            to: SocketAddr::from(([127, 0, 0, 1], port)),
            buf: vec![0; 65536],
            dtos: 0,
        };
        let started = Instant::now();
        while m
            .try_ask(&[cmd::CONNECT, 0], Duration::from_millis(300))
            .is_none()
        {
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "no XCP slave on port {port}"
            );
        }
        m
    }

    fn try_ask(&mut self, packet: &[u8], wait: Duration) -> Option<Vec<u8>> {
        let mut out = Vec::new();
        frame(&mut out, 0, packet);
        self.sock.send_to(&out, self.to).ok()?;
        let until = Instant::now() + wait;
        while Instant::now() < until {
            let Ok(n) = self.sock.recv(&mut self.buf) else {
                continue;
            };
            for (_, p) in unframe(&self.buf[..n]).unwrap_or_default() {
                if p[0] >= 0xFC {
                    return Some(p.to_vec());
                }
                self.dtos += 1;
            }
        }
        None
    }

    /// A command's answer, which must be positive.
    fn ask(&mut self, packet: &[u8]) -> Vec<u8> {
        let a = self
            .try_ask(packet, Duration::from_secs(10))
            .unwrap_or_else(|| panic!("no answer to {packet:02X?}"));
        assert_eq!(a[0], RES, "{packet:02X?} answered {a:02X?}");
        a
    }
}

/// The address of tunable `name` in the schedule's calibration segment.
fn tunable_address(name: &str) -> u32 {
    let s = skyloop_schedule::Schedule::resolve(&schedule(), &[], None)
        .unwrap()
        .schedule;
    let i = skyloop_runtime::calibrate::params(&s)
        .iter()
        .position(|p| p.name == name)
        .unwrap_or_else(|| panic!("no tunable {name}"));
    Param::address(i)
}

fn summary(out: &Path) -> serde_json::Value {
    common::summary(out)
}

/// Item 1: SHORT_DOWNLOADs flipping a switch, thousands to a datagram, for
/// as long as the run lasts. The slave takes the changes the run keeps and
/// refuses the rest, counted; the recording is whole, `plant.json` small,
/// and the folder replays.
#[test]
fn a_flood_of_calibration_writes_leaves_a_whole_run_that_replays() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = common::scratch("flood");
    let port = free_port();
    let listen = format!("127.0.0.1:{port}");
    let mut run = skyloop_command(&[
        "run",
        schedule().to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration-s",
        "3",
        "--set",
        "run.lockstep_speed_max=1",
        "--xcp",
        &listen,
        "--out",
        out.to_str().unwrap(),
    ])
    .spawn()
    .unwrap();
    let mut m = Master::connect(port);
    let a = tunable_address("nnpid.skyhook_roll_share").to_le_bytes();
    // 4000 writes of 13 bytes in one datagram, alternating 1 and 0.
    let mut datagram = Vec::new();
    for k in 0..4000u16 {
        let p = [
            cmd::SHORT_DOWNLOAD,
            1,
            0,
            0,
            a[0],
            a[1],
            a[2],
            a[3],
            (k % 2 == 0) as u8,
        ];
        frame(&mut datagram, k, &p);
    }
    m.sock.set_nonblocking(true).unwrap();
    let mut sent = 0u64;
    while run.try_wait().unwrap().is_none() {
        if m.sock.send_to(&datagram, m.to).is_ok() {
            sent += 4000;
        }
        // The answers are not waited for; read what came.
        while m.sock.recv(&mut m.buf).is_ok() {}
        std::thread::sleep(Duration::from_millis(2));
    }
    let status = run.wait().unwrap();
    assert!(status.success(), "the run under the flood: {status}");
    assert!(
        sent > MAX_CHANGES as u64 * 4,
        "the flood sent {sent} writes"
    );
    let s = summary(&out);
    let xcp = &s["xcp"];
    assert_eq!(xcp["changes"].as_array().unwrap().len(), MAX_CHANGES);
    assert!(
        xcp["changes_refused"].as_u64().unwrap() > 0,
        "the summary counts the refused changes: {xcp}"
    );
    // Taking thousands of changes allocates nothing in either loop.
    assert_eq!(
        s["timing"]["rt_allocations"],
        serde_json::json!({"plant": 0, "controller": 0})
    );
    let rec = &s["recording"];
    assert!(rec["error"].is_null(), "{rec}");
    assert_eq!(rec["dropped"], 0, "{rec}");
    assert_eq!(rec["records"], rec["records_kept"], "{rec}");
    assert_eq!(rec["records"], s["cycles"], "one record a cycle: {rec}");
    let plant_json = std::fs::metadata(out.join("plant.json")).unwrap().len();
    assert!(plant_json < 1 << 20, "plant.json is {plant_json} bytes");
    let replay = skyloop_command(&["replay", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "replay of the flooded run:\n{}\n{}",
        String::from_utf8_lossy(&replay.stdout),
        String::from_utf8_lossy(&replay.stderr)
    );
}

/// The largest DAQ set-up the slave accepts: every entry it allows
/// ([`MAX_TOTAL_ENTRIES`]) in every ODT it allows ([`MAX_ODTS`]), each entry
/// as large as a DTO lets it be, on the every-cycle event. One ODT or one
/// entry more is refused.
fn program_widest_daq(m: &mut Master) {
    // The entries spread over the ODTs as evenly as they go.
    let per_odt =
        |j: usize| MAX_TOTAL_ENTRIES * (j + 1) / MAX_ODTS - MAX_TOTAL_ENTRIES * j / MAX_ODTS;
    let refused =
        |m: &mut Master, p: &[u8]| m.try_ask(p, Duration::from_secs(10)).unwrap()[0] == 0xFE;
    m.ask(&[cmd::FREE_DAQ]);
    m.ask(&[cmd::ALLOC_DAQ, 0, 1, 0]);
    assert!(refused(m, &[cmd::ALLOC_ODT, 0, 0, 0, MAX_ODTS as u8 + 1]));
    m.ask(&[cmd::ALLOC_ODT, 0, 0, 0, MAX_ODTS as u8]);
    for j in 0..MAX_ODTS {
        m.ask(&[cmd::ALLOC_ODT_ENTRY, 0, 0, 0, j as u8, per_odt(j) as u8]);
    }
    // The ceiling: the last ODT may not grow by one entry.
    let last = MAX_ODTS - 1;
    let grown = [
        cmd::ALLOC_ODT_ENTRY,
        0,
        0,
        0,
        last as u8,
        per_odt(last) as u8 + 1,
    ];
    assert!(
        refused(m, &grown),
        "entry {} was taken",
        MAX_TOTAL_ENTRIES + 1
    );
    assert!(per_odt(0) <= MAX_ENTRIES);
    // A DTO holds its PID, a timestamp and the ODT's entries.
    let size = ((MAX_DTO as usize - 5) / per_odt(0)) as u8;
    let mut k = 0u32;
    for j in 0..MAX_ODTS {
        m.ask(&[cmd::SET_DAQ_PTR, 0, 0, 0, j as u8, 0]);
        for _ in 0..per_odt(j) {
            k += 1;
            let a = (MEASUREMENT_BASE + (k * 64) % 0x2000).to_le_bytes();
            m.ask(&[cmd::WRITE_DAQ, 0xFF, size, 0, a[0], a[1], a[2], a[3]]);
        }
    }
    m.ask(&[cmd::SET_DAQ_LIST_MODE, 0x10, 0, 0, 0, 0, 1, 0]);
    m.ask(&[cmd::START_STOP_DAQ_LIST, 1, 0, 0]);
}

/// Item 2: the largest DAQ during a lockstep run (which never drops a
/// record): the run keeps every record, samples, and ends in bounded time.
#[test]
fn the_largest_daq_during_a_lockstep_run_drops_no_record_and_ends_promptly() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = common::scratch("widest_daq");
    let port = free_port();
    let listen = format!("127.0.0.1:{port}");
    let started = Instant::now();
    let mut run = skyloop_command(&[
        "run",
        schedule().to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration-s",
        "4",
        "--set",
        "run.lockstep_speed_max=1",
        "--xcp",
        &listen,
        "--out",
        out.to_str().unwrap(),
    ])
    .spawn()
    .unwrap();
    let mut m = Master::connect(port);
    program_widest_daq(&mut m);
    // Read every DTO until the run ends, with a GET_STATUS each 0.5 s, as a
    // master does, so that the slave never takes it for gone.
    let (stop, dtos) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(m.dtos)),
    );
    let reader = {
        let (stop, dtos) = (stop.clone(), dtos.clone());
        let sock = m.sock.try_clone().unwrap();
        let to = m.to;
        std::thread::spawn(move || {
            let mut buf = vec![0u8; 65536];
            let mut status = Vec::new();
            frame(&mut status, 0, &[cmd::GET_STATUS]);
            let mut asked = Instant::now();
            while !stop.load(Ordering::Acquire) {
                if asked.elapsed() > Duration::from_millis(500) {
                    let _ = sock.send_to(&status, to);
                    asked = Instant::now();
                }
                if let Ok(n) = sock.recv(&mut buf) {
                    let n = unframe(&buf[..n])
                        .map_or(0, |ps| ps.iter().filter(|(_, p)| p[0] < 0xFC).count());
                    dtos.fetch_add(n as u64, Ordering::Relaxed);
                }
            }
        })
    };
    let status = run.wait().unwrap();
    let wall = started.elapsed();
    stop.store(true, Ordering::Release);
    reader.join().unwrap();
    assert!(status.success(), "the run with the widest DAQ: {status}");
    let s = summary(&out);
    let rec = &s["recording"];
    assert_eq!(rec["dropped"], 0, "{rec}");
    assert_eq!(rec["records"], s["cycles"], "{rec}");
    assert_eq!(s["cycles"], 4000);
    let xcp = &s["xcp"];
    assert!(xcp["dtos"].as_u64().unwrap() > 0, "the DAQ sampled: {xcp}");
    assert_eq!(xcp["daq_silent_stops"], 0, "the master kept its DAQ: {xcp}");
    assert!(dtos.load(Ordering::Acquire) > 0, "the master received DTOs");
    let shutdown_ms = s["phases"]["shutdown_ms"].as_f64().unwrap();
    assert!(shutdown_ms < 10_000.0, "shutdown took {shutdown_ms} ms");
    // Generous: a 4 s run paced at real time, on a busy machine.
    assert!(wall < Duration::from_secs(120), "the run took {wall:?}");
    eprintln!(
        "widest DAQ: {} DTOs sent ({} refused by the socket), shutdown {shutdown_ms:.0} ms, wall {wall:?}",
        xcp["dtos"], xcp["dtos_dropped"]
    );
}

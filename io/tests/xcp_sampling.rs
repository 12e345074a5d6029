//! The recorder's side of the XCP slave with the widest DAQ set-up it
//! accepts: each cycle's sampling allocates nothing (a counting allocator
//! watches the recorder's thread), and the master's commands are answered
//! while cycles are sampled.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use skyloop_io::record::CycleRecord;
use skyloop_io::xcp::daq::{MAX_ODTS, MAX_TOTAL_ENTRIES};
use skyloop_io::xcp::map::MEASUREMENT_BASE;
use skyloop_io::xcp::packet::{cmd, frame, unframe, RES};
use skyloop_io::xcp::server::MAX_DTO;
use skyloop_io::xcp::slave::Identity;
use skyloop_io::xcp::Xcp;

struct Counting;

thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

fn note() {
    let _ = WATCHING.try_with(|w| {
        if w.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Allocations `f` makes on this thread.
fn allocations(f: impl FnOnce()) -> u64 {
    COUNT.with(|c| c.set(0));
    WATCHING.with(|w| w.set(true));
    f();
    WATCHING.with(|w| w.set(false));
    COUNT.with(|c| c.get())
}

fn ask(sock: &UdpSocket, to: SocketAddr, packet: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    frame(&mut out, 0, packet);
    sock.send_to(&out, to).unwrap();
    let mut buf = vec![0u8; 65536];
    loop {
        let (n, _) = sock.recv_from(&mut buf).expect("an answer");
        if let Some(p) = unframe(&buf[..n])
            .unwrap_or_default()
            .into_iter()
            .map(|(_, p)| p.to_vec())
            .find(|p| p[0] >= 0xFC)
        {
            return p;
        }
    }
}

#[test]
fn the_widest_daq_samples_without_allocating_and_commands_are_answered_meanwhile() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut xcp = Xcp::start_on(socket, Identity::default(), Vec::new(), 1, None).unwrap();
    let to: SocketAddr = xcp.listen().parse().unwrap();
    let m = UdpSocket::bind("127.0.0.1:0").unwrap();
    m.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let per_odt = MAX_TOTAL_ENTRIES / MAX_ODTS;
    let size = ((MAX_DTO as usize - 5) / per_odt) as u8;
    let mut steps: Vec<Vec<u8>> = vec![
        vec![cmd::CONNECT, 0],
        vec![cmd::FREE_DAQ],
        vec![cmd::ALLOC_DAQ, 0, 1, 0],
        vec![cmd::ALLOC_ODT, 0, 0, 0, MAX_ODTS as u8],
    ];
    for j in 0..MAX_ODTS {
        steps.push(vec![cmd::ALLOC_ODT_ENTRY, 0, 0, 0, j as u8, per_odt as u8]);
    }
    for j in 0..MAX_ODTS {
        steps.push(vec![cmd::SET_DAQ_PTR, 0, 0, 0, j as u8, 0]);
        for e in 0..per_odt {
            let a = (MEASUREMENT_BASE + 8 * e as u32).to_le_bytes();
            steps.push(vec![cmd::WRITE_DAQ, 0xFF, size, 0, a[0], a[1], a[2], a[3]]);
        }
    }
    steps.push(vec![cmd::SET_DAQ_LIST_MODE, 0x10, 0, 0, 0, 0, 1, 0]);
    steps.push(vec![cmd::START_STOP_DAQ_LIST, 1, 0, 0]);
    for p in &steps {
        assert_eq!(ask(&m, to, p)[0], RES, "{p:02X?}");
    }
    let mut r = CycleRecord::at(1, 0, 0);
    // The first cycle copies the lists into the recorder's plan.
    xcp.offer(&r);
    let n = allocations(|| {
        for k in 2..200 {
            r.state.cycle = k;
            r.state.time_s = k as f64 * 1e-3;
            xcp.offer(&r);
        }
    });
    assert_eq!(n, 0, "allocations in 198 sampled cycles");
    // The counter counts.
    assert_eq!(allocations(|| drop(std::hint::black_box(vec![0u8; 64]))), 1);
    // DTOs of 32 ODTs a cycle are waiting; a command still gets its answer.
    assert_eq!(ask(&m, to, &[cmd::GET_STATUS])[0], RES);
    let stats = xcp.finish();
    assert_eq!(stats.dtos, 199 * MAX_ODTS as u64);
}

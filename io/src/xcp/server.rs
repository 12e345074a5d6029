//! XCP on Ethernet over UDP: the slave's own thread answers commands, and
//! the recorder's thread ([`crate::record`]) stores each cycle it drains and
//! fires the events, so that neither real-time loop ever waits on a master.
//!
//! One master at a time: the one that CONNECTed gets the answers and the DTOs.
//! DTOs are sent without waiting (`MSG_DONTWAIT`): a master that cannot keep
//! up loses DTOs, counted, and the recorder never stalls.
//!
//! The recorder holds the slave's lock only to store the cycle, tick the
//! lists and copy what changed (the lists, the calibration: bounded by
//! [`super::daq::MAX_TOTAL_ENTRIES`]); it samples and sends outside it, from
//! copies made at start, so that a DAQ set-up never stalls the commands and
//! nothing allocates per cycle.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use socket2::{SockAddr, SockRef};

use super::daq::Plan;
use super::map::{Change, Image, Map, Param};
use super::packet::{frame, unframe, XcpError};
use super::slave::{EventChannel, Identity, Slave};
use crate::record::CycleRecord;

/// The event channels, in number order: what the A2L's `EVENT`s say.
pub const EVENTS: [&str; 2] = ["plant_cycle", "controller_period"];

/// Largest DTO (bytes): well inside one Ethernet frame.
pub const MAX_DTO: u16 = 1400;

/// Where and what to serve.
#[derive(Debug, Clone, PartialEq)]
pub struct XcpOptions {
    /// `host:port` (UDP) to listen on.
    pub listen: String,
}

/// Why the slave could not start.
#[derive(Debug, thiserror::Error)]
#[error("XCP on {listen}: {why}")]
pub struct ServeError {
    /// The address asked for.
    pub listen: String,
    /// What went wrong.
    pub why: String,
}

/// Hands each new calibration to the controller: the change's number and every parameter's value.
pub type Publish = Box<dyn FnMut(u32, &[f64])>;
/// Makes the [`Publish`] in the slave's thread (an iceoryx2 port stays in the thread that made it).
pub type MakePublish = Box<dyn FnOnce() -> Result<Publish, String> + Send>;

/// What the slave did, for the run's summary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct XcpStats {
    /// Where it listened.
    pub listen: String,
    /// Command packets answered.
    pub commands: u64,
    /// DTOs sent.
    pub dtos: u64,
    /// DTOs the socket would not take at once (a master that does not keep up).
    pub dtos_dropped: u64,
    /// Calibrations taken.
    pub changes: Vec<Change>,
    /// Calibrations refused: the run had taken all it keeps.
    pub changes_refused: u64,
    /// Times the DAQ lists were stopped because the master fell silent ([`SILENCE`]).
    pub daq_silent_stops: u64,
    /// The parameters' names, by index.
    pub params: Vec<String>,
}

struct Shared {
    slave: Slave,
    map: Map,
    master: Option<SocketAddr>,
    ctr: u16,
    /// Changes handed to the controller.
    published: usize,
    /// When the master last sent a command.
    heard: std::time::Instant,
    /// DAQ stopped because the master fell silent.
    silent_stops: u64,
}

/// A master silent this long while its DAQ lists run has gone: they stop, so
/// that no cycle samples for nobody.
pub const SILENCE: Duration = Duration::from_secs(5);

/// A running slave; the recorder's thread holds it and calls [`Xcp::offer`].
pub struct Xcp {
    shared: Arc<Mutex<Shared>>,
    socket: UdpSocket,
    stop: Arc<AtomicBool>,
    commands: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
    listen: String,
    /// Plant cycles per controller period.
    ratio: u64,
    dto: Vec<u8>,
    out: Vec<u8>,
    /// Changes whose take-up has been noted (`recorded`).
    noted: u32,
    /// The DAQ lists and the memory, copied for sampling outside the lock.
    plan: Plan,
    image: Image,
    /// DTOs sent, and those the socket would not take.
    dtos: u64,
    dtos_dropped: u64,
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A thread that panicked holding it left whole values: go on with them.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Xcp {
    /// Starts the slave on `options.listen`, serving `params` and telling
    /// `identity`; `ratio` plant cycles make a controller period.
    pub fn start(
        options: &XcpOptions,
        identity: Identity,
        params: Vec<Param>,
        ratio: u64,
        publish: Option<MakePublish>,
    ) -> Result<Xcp, ServeError> {
        let socket = UdpSocket::bind(&options.listen).map_err(|e| ServeError {
            listen: options.listen.clone(),
            why: e.to_string(),
        })?;
        Self::start_on(socket, identity, params, ratio, publish)
    }

    /// [`Xcp::start`] on a socket already bound.
    pub fn start_on(
        socket: UdpSocket,
        mut identity: Identity,
        params: Vec<Param>,
        ratio: u64,
        publish: Option<MakePublish>,
    ) -> Result<Xcp, ServeError> {
        if let Ok(a) = socket.local_addr() {
            if !a.ip().is_loopback() {
                eprintln!("xcp: the slave listens on {a}, not on loopback: XCP has no protection, and anyone who can reach it can read the run and tune the controller");
            }
        }
        let at = socket
            .local_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        let fail = |why: String| ServeError {
            listen: at.clone(),
            why,
        };
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(|e| fail(e.to_string()))?;
        let listen = at.clone();
        identity.events = vec![
            EventChannel {
                name: EVENTS[0].into(),
                cycle: 1,
                unit: 6,
            },
            EventChannel {
                name: EVENTS[1].into(),
                cycle: ratio.min(255) as u8,
                unit: 6,
            },
        ];
        let map = Map::new(params);
        let image = Image::of(&map);
        let shared = Arc::new(Mutex::new(Shared {
            slave: Slave::new(identity, MAX_DTO),
            map,
            master: None,
            ctr: 0,
            published: 0,
            heard: std::time::Instant::now(),
            silent_stops: 0,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let commands = Arc::new(AtomicU64::new(0));
        let (s, st, c, sock) = (
            shared.clone(),
            stop.clone(),
            commands.clone(),
            socket.try_clone().map_err(|e| fail(e.to_string()))?,
        );
        let (made_tx, made_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("skyloop-xcp".into())
            .spawn(move || {
                crate::record::leave_real_time();
                let publish = match publish.map(|make| make()).transpose() {
                    Ok(p) => {
                        let _ = made_tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = made_tx.send(Err(e));
                        return;
                    }
                };
                serve(&sock, &s, &st, &c, publish);
            })
            .map_err(|e| fail(e.to_string()))?;
        made_rx
            .recv()
            .map_err(|_| fail("the slave's thread ended at its start".into()))?
            .map_err(fail)?;
        Ok(Xcp {
            shared,
            socket,
            stop,
            commands,
            thread: Some(thread),
            listen,
            ratio: ratio.max(1),
            dto: Vec::with_capacity(MAX_DTO as usize),
            out: Vec::with_capacity(MAX_DTO as usize + 4),
            noted: 0,
            plan: Plan::default(),
            image,
            dtos: 0,
            dtos_dropped: 0,
        })
    }

    /// Where it listens (the port chosen, for port 0).
    pub fn listen(&self) -> &str {
        &self.listen
    }

    /// A cycle the recorder drained: its measurements stored, its events
    /// fired. Returns the calibrations whose first command this cycle took
    /// up, with the task cycle and the frame that command answered.
    pub fn offer(&mut self, r: &CycleRecord) -> Vec<(Change, u64, Option<u64>)> {
        let mut guard = lock(&self.shared);
        let sh = &mut *guard;
        sh.map.store(r);
        // Timestamps are simulated time, in microseconds.
        let clock = (r.state.time_s * 1e6).round() as u64 as u32;
        sh.slave.clock = clock;
        let master = sh
            .master
            .filter(|_| sh.slave.connected() && sh.slave.daq.running());
        let mut fired = [0u64; 2];
        let mut ctr = sh.ctr;
        if master.is_some() {
            fired[0] = sh.slave.daq.tick(0);
            if r.state.cycle % self.ratio == 0 {
                fired[1] = sh.slave.daq.tick(1);
            }
            if fired != [0, 0] {
                sh.slave.daq.plan_into(&mut self.plan);
                self.image.copy_from(&sh.map);
                // The counters of this cycle's DTOs, taken now: answers sent meanwhile go on after them.
                let n = self.plan.dtos(fired[0]) + self.plan.dtos(fired[1]);
                sh.ctr = sh.ctr.wrapping_add(n as u16);
            }
        }
        let mut taken = Vec::new();
        for t in &r.take_ups[..(r.take_ups_len as usize).min(r.take_ups.len())] {
            let seq = t.calibration as u32;
            while self.noted < seq && (self.noted as usize) < sh.map.changes.len() {
                taken.push((
                    sh.map.changes[self.noted as usize],
                    t.answers_cycle,
                    t.task_cycle,
                ));
                self.noted += 1;
            }
        }
        // A change the plant applies itself (a residual signal) goes out with this cycle's frames.
        while self.noted < r.residual_seq && (self.noted as usize) < sh.map.changes.len() {
            taken.push((sh.map.changes[self.noted as usize], r.state.cycle, None));
            self.noted += 1;
        }
        drop(guard);
        if let Some(master) = master.filter(|_| fired != [0, 0]) {
            let sock = SockRef::from(&self.socket);
            let to = SockAddr::from(master);
            let (out, sent, dropped) = (&mut self.out, &mut self.dtos, &mut self.dtos_dropped);
            let mut send = |dto: &[u8]| {
                out.clear();
                frame(out, ctr, dto);
                ctr = ctr.wrapping_add(1);
                *sent += 1;
                if sock
                    .send_to_with_flags(out, &to, libc::MSG_DONTWAIT)
                    .is_err()
                {
                    *dropped += 1;
                }
            };
            for f in fired.into_iter().filter(|&f| f != 0) {
                self.plan
                    .sample(f, clock, &self.image, &mut self.dto, &mut send);
            }
        }
        taken
    }

    /// Parameter `i`'s name.
    pub fn param_name(&self, i: usize) -> String {
        lock(&self.shared)
            .map
            .params
            .get(i)
            .map(|p| p.name.clone())
            .unwrap_or_default()
    }

    /// Stops the slave; what it did.
    pub fn finish(mut self) -> XcpStats {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let sh = lock(&self.shared);
        XcpStats {
            listen: self.listen.clone(),
            commands: self.commands.load(Ordering::Acquire),
            dtos: self.dtos,
            dtos_dropped: self.dtos_dropped,
            changes: sh.map.changes.clone(),
            changes_refused: sh.map.changes_refused,
            daq_silent_stops: sh.silent_stops,
            params: sh.map.params.iter().map(|p| p.name.clone()).collect(),
        }
    }
}

impl Drop for Xcp {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The slave's thread: answers each datagram's commands, hands new calibrations on.
fn serve(
    sock: &UdpSocket,
    shared: &Mutex<Shared>,
    stop: &AtomicBool,
    commands: &AtomicU64,
    mut publish: Option<Publish>,
) {
    let mut buf = vec![0u8; 65536];
    let (mut res, mut out) = (Vec::with_capacity(256), Vec::with_capacity(2048));
    while !stop.load(Ordering::Acquire) {
        {
            let mut sh = lock(shared);
            if sh.slave.daq.running() && sh.heard.elapsed() >= SILENCE {
                let _ = sh.slave.daq.start_stop_synch(0);
                sh.silent_stops += 1;
            }
        }
        let Ok((n, from)) = sock.recv_from(&mut buf) else {
            continue;
        };
        let Some(packets) = unframe(&buf[..n]) else {
            continue;
        };
        out.clear();
        let mut guard = lock(shared);
        let sh = &mut *guard;
        // The session is the master's that connected: another sender is told so.
        let other = sh.slave.connected() && sh.master.is_some_and(|m| m != from);
        for (_, packet) in packets {
            if other {
                frame(&mut out, sh.ctr, &[0xFE, XcpError::CmdBusy as u8]);
                sh.ctr = sh.ctr.wrapping_add(1);
                continue;
            }
            sh.heard = std::time::Instant::now();
            if sh.slave.handle(packet, &mut sh.map, &mut res) {
                commands.fetch_add(1, Ordering::Relaxed);
                frame(&mut out, sh.ctr, &res);
                sh.ctr = sh.ctr.wrapping_add(1);
            }
        }
        if !other {
            sh.master = sh.slave.connected().then_some(from);
        }
        if sh.published < sh.map.changes.len() {
            sh.published = sh.map.changes.len();
            if let Some(p) = &mut publish {
                let values: Vec<f64> = sh.map.params.iter().map(|p| p.value).collect();
                p(sh.published as u32, &values);
            }
        }
        drop(guard);
        if !out.is_empty() {
            let _ = sock.send_to(&out, from);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sends one framed command from `sock` to the slave at `to`; its answer.
    fn ask(sock: &UdpSocket, to: SocketAddr, packet: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        frame(&mut out, 0, packet);
        sock.send_to(&out, to).unwrap();
        let mut buf = [0u8; 512];
        let (n, _) = sock.recv_from(&mut buf).unwrap();
        buf[4..n].to_vec()
    }

    #[test]
    fn the_session_stays_with_the_master_that_connected() {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        let xcp = Xcp::start_on(socket, Identity::default(), Vec::new(), 1, None).unwrap();
        let at: SocketAddr = xcp.listen().parse().unwrap();
        let (a, b) = (
            UdpSocket::bind("127.0.0.1:0").unwrap(),
            UdpSocket::bind("127.0.0.1:0").unwrap(),
        );
        for s in [&a, &b] {
            s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        }
        // CONNECT from the first master: a positive answer.
        assert_eq!(ask(&a, at, &[0xFF, 0x00])[0], 0xFF);
        // A second sender, even its DISCONNECT, is told the slave is busy.
        assert_eq!(ask(&b, at, &[0xFE]), [0xFE, XcpError::CmdBusy as u8]);
        assert_eq!(ask(&b, at, &[0xFF, 0x00]), [0xFE, XcpError::CmdBusy as u8]);
        // The first still holds its session; once it disconnects, another may connect.
        assert_eq!(ask(&a, at, &[0xFE]), [0xFF]);
        assert_eq!(ask(&b, at, &[0xFF, 0x00])[0], 0xFF);
        drop(xcp);
    }

    #[test]
    fn dtos_sampled_outside_the_lock_carry_the_cycle_and_the_calibration() {
        use super::super::map::{signals, Param, MEASUREMENT_BASE};
        let param = Param {
            name: "k".into(),
            unit: String::new(),
            doc: String::new(),
            min: 0.0,
            max: 10.0,
            switch: false,
            writable: true,
            value: 2.0,
        };
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut xcp = Xcp::start_on(socket, Identity::default(), vec![param], 1, None).unwrap();
        let at: SocketAddr = xcp.listen().parse().unwrap();
        let m = UdpSocket::bind("127.0.0.1:0").unwrap();
        m.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let heave = signals()
            .into_iter()
            .find(|s| s.name == "plant_state.heave_m")
            .unwrap()
            .address
            .to_le_bytes();
        let k = Param::address(0).to_le_bytes();
        let steps: &[&[u8]] = &[
            &[0xFF, 0x00],
            &[0xD6],
            &[0xD5, 0x00, 0x01, 0x00],
            &[0xD4, 0x00, 0x00, 0x00, 0x01],
            &[0xD3, 0x00, 0x00, 0x00, 0x00, 0x02],
            &[0xE2, 0x00, 0x00, 0x00, 0x00, 0x00],
            &[
                0xE1, 0xFF, 0x08, 0x00, heave[0], heave[1], heave[2], heave[3],
            ],
            &[0xE1, 0xFF, 0x08, 0x00, k[0], k[1], k[2], k[3]],
            &[0xE0, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00],
            &[0xDE, 0x01, 0x00, 0x00],
        ];
        for p in steps {
            assert_eq!(ask(&m, at, p)[0], 0xFF, "{p:02X?}");
        }
        let dto = |xcp: &mut Xcp, heave_m: f64| {
            let mut r = CycleRecord::at(1, 0, 0);
            r.state.heave_m = heave_m;
            xcp.offer(&r);
            let mut buf = [0u8; 64];
            let (n, _) = m.recv_from(&mut buf).unwrap();
            buf[4..n].to_vec()
        };
        let mut want = vec![0x00];
        want.extend_from_slice(&0.125f64.to_le_bytes());
        want.extend_from_slice(&2.0f64.to_le_bytes());
        assert_eq!(dto(&mut xcp, 0.125), want);
        // A calibration between cycles is in the next cycle's DTO.
        let mut download = vec![0xED, 0x08, 0x00, 0x00];
        download.extend_from_slice(&k);
        download.extend_from_slice(&7.5f64.to_le_bytes());
        assert_eq!(ask(&m, at, &download), [0xFF]);
        let mut want = vec![0x00];
        want.extend_from_slice(&(-0.5f64).to_le_bytes());
        want.extend_from_slice(&7.5f64.to_le_bytes());
        assert_eq!(dto(&mut xcp, -0.5), want);
        assert!(MEASUREMENT_BASE < u32::from_le_bytes(heave));
        let stats = xcp.finish();
        assert_eq!((stats.dtos, stats.dtos_dropped), (2, 0));
    }
}

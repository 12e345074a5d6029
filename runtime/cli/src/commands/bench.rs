//! `skyloop bench`: each figure beside a baseline measured in the same call.
//!
//! 1. `wake`: wake-up latency of skyloop's scheduler loop (absolute
//!    `clock_nanosleep`, SCHED_FIFO, mlockall) against `cyclictest -m -p <prio>
//!    -i 1000` (rt-tests), run back to back for the same number of cycles.
//! 2. `ipc`: round trip plant -> controller -> plant over skyloop's services and
//!    message types against a raw iceoryx2 ping-pong with the same payload sizes.
//! 3. `lockstep`: throughput of the two-process loop in simulated seconds per
//!    wall second, beside the one-process `simulate` loop on the same schedule.
//! 4. `can`: round trip over skyloop's DBC frames with E2E against raw CAN_RAW
//!    frames of the same sizes, on a SocketCAN interface.
//!
//! Every round trip runs through one routine ([`round_trips`]) against an echo
//! process (`skyloop bench-echo`): a ready handshake (the first trip resent
//! until it is answered: the first frames under emulation are slow), warm-up
//! trips, then the timed ones; a trip that is not answered fails with what came
//! back instead.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use iceoryx2::prelude::*;
use skyloop_io::can::socket::CanPort;
use skyloop_io::messages::{CommandMsg, SensorMsg};
use skyloop_io::shm::{latest, send, ControllerPorts, Link, PlantPorts};
use skyloop_runtime::node::bus::{ControllerCan, FromBus, PlantCan};
use skyloop_runtime::rt::now_ns;
use skyloop_runtime::schedule::Schedule;
use skyloop_runtime::timing::{Hist, Stats};

/// The parts of the bench.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Part {
    /// Wake-up latency against cyclictest.
    Wake,
    /// Shared-memory round trip against raw iceoryx2.
    Ipc,
    /// Two-process lockstep throughput against the one-process loop.
    Lockstep,
    /// CAN round trip against raw CAN_RAW (needs a CAN interface).
    Can,
}

/// Arguments of `skyloop bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Cycles of each half of a wake-up pair: a realtime run of the schedule, then cyclictest (1 ms each).
    #[arg(long, default_value_t = 4_000, value_parser = clap::value_parser!(u64).range(1000..=3_600_000))]
    pub wake_cycles: u64,
    /// Alternating pairs of the wake-up comparison.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=100))]
    pub wake_pairs: u64,
    /// Round trips of the IPC and CAN comparisons.
    #[arg(long, default_value_t = 50_000, value_parser = clap::value_parser!(u64).range(100..=10_000_000))]
    pub round_trips: u64,
    /// Schedule of the lockstep throughput run (and the CAN layout).
    #[arg(long, default_value = "schedules/ride_grade_b_80kmh.toml")]
    pub schedule: PathBuf,
    /// Only these parts, comma-separated; all but can by default.
    #[arg(long, value_delimiter = ',', value_enum)]
    pub only: Vec<Part>,
    /// The CAN interface of the `can` part.
    #[arg(long, default_value = "vcan0")]
    pub can_iface: String,
}

/// Which transport the echo process serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EchoKind {
    /// skyloop's services and messages.
    Skyloop,
    /// Plain iceoryx2 byte arrays.
    Raw,
    /// skyloop's CAN frames (DBC, E2E).
    Can,
    /// Plain CAN_RAW frames of the same sizes.
    CanRaw,
}

/// Arguments of the hidden echo process.
#[derive(Debug, Args)]
pub struct EchoArgs {
    /// Transport.
    #[arg(long, value_enum)]
    pub kind: EchoKind,
    /// Run id scoping the services.
    #[arg(long)]
    pub run_id: String,
    /// Schedule (CAN layout) for the CAN kinds.
    #[arg(long)]
    pub schedule: Option<PathBuf>,
    /// CAN interface for the CAN kinds.
    #[arg(long, default_value = "vcan0")]
    pub can_iface: String,
}

/// Runs the command.
pub fn run(args: &BenchArgs) -> Result<()> {
    let wanted = |p: Part| if args.only.is_empty() { p != Part::Can } else { args.only.contains(&p) };
    if wanted(Part::Wake) {
        bench_wake(args)?;
    }
    if wanted(Part::Ipc) {
        bench_ipc(args)?;
    }
    if wanted(Part::Lockstep) {
        bench_lockstep(args)?;
    }
    if wanted(Part::Can) {
        bench_can(args)?;
    }
    Ok(())
}

fn ratio_row(name: &str, ours: &Stats, base: &Stats) {
    println!(
        "{name:<34} p50 {:>8.1} us vs {:>8.1} us ({:.2}x)   p99 {:>8.1} us vs {:>8.1} us ({:.2}x)",
        ours.p50,
        base.p50,
        ours.p50 / base.p50.max(1e-9),
        ours.p99,
        base.p99,
        ours.p99 / base.p99.max(1e-9)
    );
}

fn stats_line(s: &Stats) -> String {
    format!("p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us", s.p50, s.p99, s.p999, s.max)
}

// ---------------------------------------------------------------- round trips

/// What came back on the pinging side.
enum Answer {
    /// The answer to this trip.
    Trip(u64),
    /// Something else, said as it would be in an error.
    Other(String),
}

/// The pinging end of one transport.
trait Pinger {
    /// Sends trip `k`.
    fn send(&mut self, k: u64) -> Result<()>;
    /// Looks once for what came back.
    fn poll(&mut self) -> Option<Answer>;
}

/// How long the echo has to answer the first trip, resent every 100 ms.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(30);
/// How long any later trip may take.
const TRIP_TIMEOUT_NS: u64 = 1_000_000_000;

/// Waits for the answer to trip `k` until `deadline_ns`; the last other thing seen if none came.
fn await_trip(p: &mut impl Pinger, k: u64, deadline_ns: u64) -> Result<(), Option<String>> {
    let mut other = None;
    loop {
        match p.poll() {
            Some(Answer::Trip(t)) if t == k => return Ok(()),
            Some(Answer::Trip(t)) => other = Some(format!("the answer to trip {t}")),
            Some(Answer::Other(what)) => other = Some(what),
            None => {}
        }
        if now_ns() > deadline_ns {
            return Err(other);
        }
        std::hint::spin_loop();
    }
}

/// `n` timed round trips after the handshake and `warmup` untimed ones.
fn round_trips(name: &str, p: &mut impl Pinger, echo: &mut Child, n: u64, warmup: u64) -> Result<Hist> {
    let result = (|| {
        let give_up = Instant::now() + HANDSHAKE_TIMEOUT;
        let mut k = 0;
        loop {
            p.send(k)?;
            if await_trip(p, k, now_ns() + 100_000_000).is_ok() {
                break;
            }
            if let Ok(Some(status)) = echo.try_wait() {
                bail!("{name}: the echo process ended before answering: {status}");
            }
            if Instant::now() > give_up {
                bail!("{name}: the echo process did not answer within {HANDSHAKE_TIMEOUT:?}");
            }
            k += 1;
        }
        let mut h = Hist::new();
        for i in 1..=warmup + n {
            let trip = k + i;
            let t0 = now_ns();
            p.send(trip)?;
            if let Err(other) = await_trip(p, trip, t0 + TRIP_TIMEOUT_NS) {
                let what = other.unwrap_or_else(|| "nothing".into());
                bail!("{name}: no answer to trip {trip} within 1 s; {what} came back instead");
            }
            if i > warmup {
                h.record_ns((now_ns() - t0) as i64);
            }
        }
        Ok(h)
    })();
    let _ = echo.kill();
    let _ = echo.wait();
    result
}

fn spawn_echo(kind: &str, run_id: &str, args: &BenchArgs) -> Result<Child> {
    let exe = std::env::current_exe()?;
    Command::new(exe)
        .args(["bench-echo", "--kind", kind, "--run-id", run_id, "--can-iface", &args.can_iface])
        .arg("--schedule")
        .arg(&args.schedule)
        .stdin(Stdio::null())
        .spawn()
        .context("cannot start the echo process")
}

const SENSOR_BYTES: usize = std::mem::size_of::<SensorMsg>();
const COMMAND_BYTES: usize = std::mem::size_of::<CommandMsg>();

fn sensor(k: u64) -> SensorMsg {
    SensorMsg { cycle: k, published_ns: 0, time_s: 0.0, values: [0.0; 14], valid: (1 << 14) - 1, alive_counter: k as u8, reserved: [0; 3] }
}

fn command(cycle: u64) -> CommandMsg {
    CommandMsg { cycle, sensor_published_ns: 0, sent_ns: 0, wake_latency_ns: 0, exec_ns: 0, task_cycle: 0, current_cmd_a: [0.5; 4], desired_force_n: [0.0; 4], gains: [0.0; 6], failsafe: 0, wire_counter: 0,
            reserved: [0; 6] }
}

struct SkyloopShm(PlantPorts);

impl Pinger for SkyloopShm {
    fn send(&mut self, k: u64) -> Result<()> {
        send(&self.0.sensor, sensor(k)).map_err(anyhow::Error::msg)
    }
    fn poll(&mut self) -> Option<Answer> {
        latest(&self.0.command).map(|c| Answer::Trip(c.cycle))
    }
}

type RawPub<const N: usize> = iceoryx2::port::publisher::Publisher<ipc::Service, [u8; N], ()>;
type RawSub<const N: usize> = iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8; N], ()>;

struct RawShm {
    ping: RawPub<SENSOR_BYTES>,
    pong: RawSub<COMMAND_BYTES>,
}

impl Pinger for RawShm {
    fn send(&mut self, k: u64) -> Result<()> {
        let mut payload = [0u8; SENSOR_BYTES];
        payload[..8].copy_from_slice(&k.to_le_bytes());
        self.ping.send_copy(payload).map(|_| ()).map_err(|e| anyhow::anyhow!("{e:?}"))
    }
    fn poll(&mut self) -> Option<Answer> {
        match self.pong.receive() {
            Ok(Some(s)) => Some(Answer::Trip(u64::from_le_bytes(s[..8].try_into().unwrap_or_default()))),
            _ => None,
        }
    }
}

struct SkyloopCan(PlantCan);

impl Pinger for SkyloopCan {
    fn send(&mut self, k: u64) -> Result<()> {
        self.0.send_sensor(k, &sensor(k));
        Ok(())
    }
    fn poll(&mut self) -> Option<Answer> {
        match self.0.poll()? {
            FromBus::Command(c) => Some(Answer::Trip(c.cycle)),
            FromBus::Bad => Some(Answer::Other(format!("a frame refused by its checks (receiver counted {:?})", self.0.counters))),
        }
    }
}

struct RawCan {
    port: CanPort,
    frames: usize,
    bytes: usize,
    fd: bool,
}

impl Pinger for RawCan {
    fn send(&mut self, k: u64) -> Result<()> {
        let mut data = [0u8; 64];
        data[..8].copy_from_slice(&k.to_le_bytes());
        for f in 0..self.frames {
            self.port.send(0x300 + f as u16, &data[..self.bytes], self.fd)?;
        }
        Ok(())
    }
    fn poll(&mut self) -> Option<Answer> {
        let r = self.port.recv()?;
        if r.id == 0x380 {
            Some(Answer::Trip(u64::from_le_bytes(r.data[..8].try_into().unwrap_or_default())))
        } else {
            Some(Answer::Other(format!("frame 0x{:x}", r.id)))
        }
    }
}

fn raw_service<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>> {
    let sname: ServiceName = name.try_into().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    node.service_builder(&sname).publish_subscribe::<T>().open_or_create().map_err(|e| anyhow::anyhow!("{name}: {e:?}"))
}

fn raw_node() -> Result<Node<ipc::Service>> {
    set_log_level(LogLevel::Error);
    NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().map_err(|e| anyhow::anyhow!("{e:?}"))
}

fn bench_ipc(args: &BenchArgs) -> Result<()> {
    let n = args.round_trips;
    println!("round trip over shared memory, {n} trips, two busy-polling processes, {SENSOR_BYTES} B out and {COMMAND_BYTES} B back");
    let run_id = format!("bench-{}", std::process::id());
    let link = Link::open(&run_id, "skyloop-bench")?;
    let mut echo = spawn_echo("skyloop", &run_id, args)?;
    let ours = round_trips("skyloop services", &mut SkyloopShm(link.plant_ports()?), &mut echo, n, 1000)?.stats_us();
    let node = raw_node()?;
    let ping = raw_service::<[u8; SENSOR_BYTES]>(&node, &format!("skyloop-bench-raw/{run_id}/ping"))?.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let pong = raw_service::<[u8; COMMAND_BYTES]>(&node, &format!("skyloop-bench-raw/{run_id}/pong"))?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut echo = spawn_echo("raw", &run_id, args)?;
    let raw = round_trips("raw iceoryx2", &mut RawShm { ping, pong }, &mut echo, n, 1000)?.stats_us();
    println!("  skyloop services: {}", stats_line(&ours));
    println!("  raw iceoryx2:     {}", stats_line(&raw));
    ratio_row("  round trip, skyloop / raw", &ours, &raw);
    triggers(args, &raw)
}

/// Time- against frame-triggered controller in realtime runs of the schedule:
/// end-to-end latency, and each node's CPU share, beside the raw round trip.
fn triggers(args: &BenchArgs, raw: &Stats) -> Result<()> {
    println!("end to end, frame publication to command take-up, in 5 s realtime runs of {}", args.schedule.display());
    let out = std::env::temp_dir().join(format!("skyloop-bench-trigger-{}", std::process::id()));
    let mut frame_p99 = (f64::NAN, f64::NAN);
    for (name, set) in [("time-triggered (phase 200 us)", None), ("frame-triggered", Some(r#"realtime.task=[{name="controller",period_us=1000,trigger="frame"}]"#))] {
        let mut cmd = Command::new(std::env::current_exe()?);
        cmd.arg("run").arg(&args.schedule).args(["--mode", "realtime", "--duration-s", "5", "--set", "realtime.floor_s=0", "--record", "off", "--out"]).arg(&out);
        if let Some(s) = set {
            cmd.args(["--set", s]);
        }
        let o = cmd.output().context("cannot start skyloop run")?;
        if !o.status.success() {
            bail!("the {name} run failed: {}", String::from_utf8_lossy(&o.stderr));
        }
        let read = |f: &str| -> Result<serde_json::Value> { Ok(serde_json::from_str(&std::fs::read_to_string(out.join(f))?)?) };
        let (s, p, c) = (read("summary.json")?, read("plant.json")?, read("controller.json")?);
        let e2e = &s["timing"]["e2e_latency_us"];
        let exec99 = p["exec_controller_us"]["p99"].as_f64().unwrap_or(f64::NAN);
        let wall = p["loop_wall_s"].as_f64().unwrap_or(f64::NAN);
        let share = |v: &serde_json::Value| v["cpu_s"].as_f64().unwrap_or(f64::NAN) / wall * 100.0;
        println!(
            "  {name:<30} e2e p50 {:>7.1} us  p99 {:>7.1} us   controller exec p99 {exec99:.1} us   CPU: plant {:.0} %, controller {:.0} %",
            e2e["p50"].as_f64().unwrap_or(f64::NAN),
            e2e["p99"].as_f64().unwrap_or(f64::NAN),
            share(&p),
            share(&c)
        );
        if set.is_some() {
            frame_p99 = (e2e["p99"].as_f64().unwrap_or(f64::NAN), exec99);
        }
    }
    let _ = std::fs::remove_dir_all(&out);
    let bound = 3.0 * (raw.p99 + frame_p99.1);
    println!(
        "  goal: frame-triggered e2e p99 within 3x (raw round trip p99 {:.1} us + controller exec p99 {:.1} us) = {bound:.1} us: {} ({:.1} us)",
        raw.p99,
        frame_p99.1,
        if frame_p99.0 <= bound { "met" } else { "missed" },
        frame_p99.0
    );
    Ok(())
}

fn bench_can(args: &BenchArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let fd = schedule.can.layout.is_fd();
    let n = args.round_trips;
    let (frames, bytes) = if fd { (1, 64) } else { (5, 8) };
    let place = if std::env::var_os("SKYLOOP_IN_VM").is_some() { "in the qemu guest (software emulation)" } else { "on this host" };
    println!("CAN round trip on {} {place}, {n} trips: {frames} x {bytes} B out, 1 x {bytes} B back", args.can_iface);
    // skyloop's frames: DBC packing, E2E, the plant's and controller's code paths.
    let mut ours = SkyloopCan(PlantCan::open(&args.can_iface, &schedule)?);
    let mut echo = spawn_echo("can", "can", args)?;
    let o = round_trips("skyloop CAN frames", &mut ours, &mut echo, n, 100)?.stats_us();
    drop(ours);
    let mut raw = RawCan { port: CanPort::open(&args.can_iface)?, frames, bytes, fd };
    let mut echo = spawn_echo("can-raw", "can", args)?;
    let r = round_trips("raw CAN_RAW", &mut raw, &mut echo, n, 100)?.stats_us();
    println!("  skyloop frames:   {}", stats_line(&o));
    println!("  raw CAN_RAW echo: {}", stats_line(&r));
    ratio_row("  CAN round trip, skyloop / raw", &o, &r);
    Ok(())
}

// ---------------------------------------------------------------- echo side

/// The answering end of one transport.
trait Echo {
    /// Answers what has come in, if anything; true when it answered.
    fn answer(&mut self) -> Result<bool>;
}

struct SkyloopShmEcho {
    ports: ControllerPorts,
    last: Option<u64>,
}

impl Echo for SkyloopShmEcho {
    fn answer(&mut self) -> Result<bool> {
        match latest(&self.ports.sensor) {
            Some(m) if Some(m.cycle) != self.last => {
                self.last = Some(m.cycle);
                send(&self.ports.command, command(m.cycle)).map_err(anyhow::Error::msg)?;
                Ok(true)
            }
            _ => Ok(false),
        }
    }
}

struct RawShmEcho {
    ping: RawSub<SENSOR_BYTES>,
    pong: RawPub<COMMAND_BYTES>,
}

impl Echo for RawShmEcho {
    fn answer(&mut self) -> Result<bool> {
        match self.ping.receive() {
            Ok(Some(s)) => {
                let mut reply = [0u8; COMMAND_BYTES];
                reply[..8].copy_from_slice(&s[..8]);
                self.pong.send_copy(reply).map_err(|e| anyhow::anyhow!("{e:?}"))?;
                Ok(true)
            }
            _ => Ok(false),
        }
    }
}

struct SkyloopCanEcho(ControllerCan);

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

struct RawCanEcho {
    port: CanPort,
    frames: usize,
    bytes: usize,
    fd: bool,
    seen: usize,
}

impl Echo for RawCanEcho {
    fn answer(&mut self) -> Result<bool> {
        let Some(r) = self.port.recv() else { return Ok(false) };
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
        self.port.send(0x380, &reply[..self.bytes], self.fd)?;
        Ok(true)
    }
}

/// Answers until idle for 5 s after the last answer (60 s before the first), or
/// until the bench that started it is gone.
fn serve(e: &mut impl Echo) -> Result<()> {
    let parent = std::os::unix::process::parent_id();
    let mut last = Instant::now();
    let mut answered_any = false;
    let mut spins = 0u32;
    loop {
        if e.answer()? {
            last = Instant::now();
            answered_any = true;
        }
        spins = spins.wrapping_add(1);
        if spins % 65_536 == 0 {
            let idle = last.elapsed();
            if std::os::unix::process::parent_id() != parent || idle > Duration::from_secs(if answered_any { 5 } else { 60 }) {
                return Ok(());
            }
        }
        std::hint::spin_loop();
    }
}

/// The echo side of the round-trip comparisons.
pub fn echo(args: &EchoArgs) -> Result<()> {
    let layout = || -> Result<(bool, usize, usize)> {
        let schedule = Schedule::load(args.schedule.as_deref().context("--schedule")?)?;
        let fd = schedule.can.layout.is_fd();
        Ok((fd, if fd { 1 } else { 5 }, if fd { 64 } else { 8 }))
    };
    match args.kind {
        EchoKind::Skyloop => {
            let link = Link::open(&args.run_id, "skyloop-bench-echo")?;
            serve(&mut SkyloopShmEcho { ports: link.controller_ports()?, last: None })
        }
        EchoKind::Raw => {
            let node = raw_node()?;
            let ping = raw_service::<[u8; SENSOR_BYTES]>(&node, &format!("skyloop-bench-raw/{}/ping", args.run_id))?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let pong = raw_service::<[u8; COMMAND_BYTES]>(&node, &format!("skyloop-bench-raw/{}/pong", args.run_id))?.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            serve(&mut RawShmEcho { ping, pong })
        }
        EchoKind::Can => {
            let schedule = Schedule::load(args.schedule.as_deref().context("--schedule")?)?;
            serve(&mut SkyloopCanEcho(ControllerCan::open(&args.can_iface, &schedule)?))
        }
        EchoKind::CanRaw => {
            let (fd, frames, bytes) = layout()?;
            serve(&mut RawCanEcho { port: CanPort::open(&args.can_iface)?, frames, bytes, fd, seen: 0 })
        }
    }
}

// ---------------------------------------------------------------- wake-up and lockstep

/// cyclictest with the plant task's period, priority and CPU, for `cycles` cycles.
fn cyclictest(period_ns: u64, priority: u8, cpu: Option<usize>, cycles: u64) -> Result<Stats> {
    let mut cmd = Command::new("cyclictest");
    cmd.args(["-m", "-p", &priority.to_string(), "-i", &(period_ns / 1000).to_string(), "-l", &cycles.to_string(), "-h", "20000", "-q"]);
    if let Some(c) = cpu {
        cmd.args(["-a", &c.to_string()]);
    }
    let out = match cmd.output() {
        Ok(o) if o.status.success() => o,
        Ok(o) => bail!("cyclictest failed ({}): {}", o.status, String::from_utf8_lossy(&o.stderr).trim()),
        Err(e) => bail!("cyclictest not found ({e}): install Debian's rt-tests (apt-get install rt-tests)"),
    };
    Ok(cyclictest_stats(&String::from_utf8_lossy(&out.stdout)))
}

/// The plant node's own wake-up latency in a realtime run of `schedule`, as users run it.
fn plant_wake(schedule: &std::path::Path, duration_s: f64, out: &std::path::Path) -> Result<Stats> {
    let o = Command::new(std::env::current_exe()?)
        .arg("run")
        .arg(schedule)
        .args(["--mode", "realtime", "--duration-s", &duration_s.to_string(), "--set", "realtime.floor_s=0", "--out"])
        .arg(out)
        .output()
        .context("cannot start skyloop run")?;
    if !o.status.success() {
        bail!("the realtime run failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let w = &s["timing"]["wake_latency_us"];
    let f = |k: &str| w[k].as_f64().unwrap_or(f64::NAN);
    Ok(Stats { count: w["count"].as_u64().unwrap_or(0), mean: f("mean"), p50: f("p50"), p90: f("p90"), p99: f("p99"), p999: f("p999"), max: f("max") })
}

fn bench_wake(args: &BenchArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let plant = schedule.realtime.plant;
    let (n, pairs) = (args.wake_cycles, args.wake_pairs as usize);
    let cpu = plant.cpu.map(|c| c.to_string()).unwrap_or_else(|| "any".into());
    println!(
        "wake-up latency of the plant node's own loop ({}, realtime, {n} cycles) against cyclictest -m -p {} -i {} -a {cpu}, {pairs} alternating pairs",
        schedule.name,
        plant.priority,
        plant.period_ns / 1000
    );
    let out = std::env::temp_dir().join(format!("skyloop-bench-wake-{}", std::process::id()));
    let bar = super::progress(2 * pairs as u64, "runs");
    let mut rows = Vec::new();
    for _ in 0..pairs {
        let ours = plant_wake(&args.schedule, n as f64 * plant.period_ns as f64 * 1e-9, &out)?;
        bar.inc(1);
        let base = cyclictest(plant.period_ns, plant.priority, plant.cpu, n)?;
        bar.inc(1);
        rows.push((ours, base));
    }
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&out);
    for (k, (ours, base)) in rows.iter().enumerate() {
        ratio_row(&format!("  pair {}", k + 1), ours, base);
    }
    let spread = |f: fn(&Stats) -> f64| {
        let r: Vec<f64> = rows.iter().map(|(o, b)| f(o) / f(b).max(1e-9)).collect();
        let (lo, hi) = r.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(*x), b.max(*x)));
        (median(r), lo, hi)
    };
    let (m50, lo50, hi50) = spread(|s| s.p50);
    let (m99, lo99, hi99) = spread(|s| s.p99);
    println!("  plant node / cyclictest, median of the pairs' ratios: p50 {m50:.2}x (spread {lo50:.2}-{hi50:.2}), p99 {m99:.2}x (spread {lo99:.2}-{hi99:.2})");
    Ok(())
}

/// Percentiles from cyclictest's `-h` histogram (one microsecond per bucket).
fn cyclictest_stats(text: &str) -> Stats {
    let mut buckets: Vec<(u64, u64)> = Vec::new();
    let mut max = 0.0;
    for line in text.lines() {
        let mut it = line.split_whitespace();
        if let (Some(a), Some(b), None) = (it.next(), it.next(), it.next()) {
            if let (Ok(us), Ok(count)) = (a.parse::<u64>(), b.parse::<u64>()) {
                buckets.push((us, count));
            }
        }
        if let Some(v) = line.strip_prefix("# Max Latencies:") {
            max = v.trim().parse::<f64>().unwrap_or(0.0);
        }
    }
    let total: u64 = buckets.iter().map(|b| b.1).sum();
    let q = |p: f64| {
        let target = (p * total as f64).ceil() as u64;
        let mut acc = 0;
        for &(us, c) in &buckets {
            acc += c;
            if acc >= target.max(1) {
                return us as f64;
            }
        }
        max
    };
    let mean = buckets.iter().map(|&(us, c)| us as f64 * c as f64).sum::<f64>() / total.max(1) as f64;
    Stats { count: total, mean, p50: q(0.5), p90: q(0.9), p99: q(0.99), p999: q(0.999), max }
}

/// One lockstep run's figures, read from its summary.
struct LockstepRun {
    loop_s: f64,
    wall_s: f64,
    startup_ms: f64,
    shutdown_ms: f64,
    bytes: f64,
}

/// A lockstep run of `schedule` with recording `variant` (`--set` overrides), as users run it.
fn lockstep_run(schedule: &std::path::Path, out: &std::path::Path, variant: &[&str]) -> Result<LockstepRun> {
    let mut cmd = Command::new(std::env::current_exe()?);
    cmd.arg("run").arg(schedule).args(["--mode", "lockstep", "--out"]).arg(out);
    for v in variant {
        cmd.args(["--set", v]);
    }
    let o = cmd.output().context("cannot start skyloop run")?;
    if !o.status.success() {
        bail!("the lockstep run failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let f = |k: &str| s["phases"][k].as_f64().unwrap_or(f64::NAN);
    Ok(LockstepRun { loop_s: f("loop_s"), wall_s: f("wall_s"), startup_ms: f("startup_ms"), shutdown_ms: f("shutdown_ms"), bytes: s["recording"]["bytes"].as_f64().unwrap_or(0.0) })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench_lockstep(args: &BenchArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let sim_s = schedule.duration_s;
    println!("lockstep throughput, {} ({sim_s} s simulated), the two-process run as `skyloop run --mode lockstep` makes it", schedule.name);
    let started = Instant::now();
    let _ = skyloop_runtime::closed_loop::simulate(&schedule, schedule.controller, None);
    let one_process = sim_s / started.elapsed().as_secs_f64();
    let out = std::env::temp_dir().join(format!("skyloop-bench-{}", std::process::id()));
    let variants: [(&str, &[&str]); 4] = [
        ("full, protobuf", &[]),
        ("full, json", &["record.encoding=\"json\""]),
        ("preview 100 Hz", &["record.mode=\"preview\""]),
        ("off", &["record.mode=\"off\""]),
    ];
    // Rounds of every variant in turn, so that the machine's drift falls on all alike.
    const ROUNDS: usize = 5;
    let mut runs: Vec<Vec<LockstepRun>> = variants.iter().map(|_| Vec::new()).collect();
    let bar = super::progress((ROUNDS * variants.len()) as u64, "runs");
    for _ in 0..ROUNDS {
        for (i, (_, v)) in variants.iter().enumerate() {
            runs[i].push(lockstep_run(&args.schedule, &out, v)?);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&out);
    println!("  {:<16} {:>12} {:>12} {:>12} {:>12} {:>14}   (medians of {ROUNDS} alternating rounds)", "recording", "loop x real", "wall x real", "start-up ms", "shutdown ms", "kB per sim s");
    for ((name, _), r) in variants.iter().zip(&runs) {
        let m = |f: fn(&LockstepRun) -> f64| median(r.iter().map(f).collect());
        println!(
            "  {name:<16} {:>12.0} {:>12.0} {:>12.1} {:>12.1} {:>14.0}",
            sim_s / m(|x| x.loop_s),
            sim_s / m(|x| x.wall_s),
            m(|x| x.startup_ms),
            m(|x| x.shutdown_ms),
            m(|x| x.bytes) / sim_s / 1e3
        );
    }
    println!("  one process, simulate: {one_process:.0}x real time (the loop without processes, transport or recording)");
    let full_wall = sim_s / median(runs[0].iter().map(|x| x.wall_s).collect());
    let full_loop = sim_s / median(runs[0].iter().map(|x| x.loop_s).collect());
    let kbps = median(runs[0].iter().map(|x| x.bytes).collect()) / sim_s / 1e3;
    let verdict = |ok: bool| if ok { "met" } else { "missed" };
    println!("  goal: full recording at least 100x real time: loop {} ({full_loop:.0}x), wall {} ({full_wall:.0}x)", verdict(full_loop >= 100.0), verdict(full_wall >= 100.0));
    println!("  goal: full recording at most 150 kB per simulated second: {} ({kbps:.0} kB)", verdict(kbps <= 150.0));
    let (up, down) = (median(runs[0].iter().map(|x| x.startup_ms).collect()), median(runs[0].iter().map(|x| x.shutdown_ms).collect()));
    println!("  goal: start-up and shutdown under 100 ms each: {} ({up:.0} ms, {down:.0} ms)", verdict(up < 100.0 && down < 100.0));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclictest_histograms_give_their_percentiles() {
        let text = "# Histogram\n000010 50\n000011 40\n000020 9\n000100 1\n# Max Latencies: 00100\n";
        let s = cyclictest_stats(text);
        assert_eq!((s.count, s.p50, s.p90, s.p99, s.max), (100, 10.0, 11.0, 20.0, 100.0));
    }
}

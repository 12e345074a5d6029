//! `skyloop bench`: each figure beside a baseline measured in the same call.
//!
//! 1. Wake-up latency of skyloop's scheduler loop (absolute `clock_nanosleep`,
//!    SCHED_FIFO, mlockall) against `cyclictest -m -p <prio> -i 1000` (rt-tests),
//!    run back to back for the same number of cycles.
//! 2. Round trip plant -> controller -> plant over skyloop's services and message
//!    types against a raw iceoryx2 ping-pong with the same payload sizes, each
//!    between two processes that busy-poll.
//! 3. Lockstep throughput of the two-process loop in simulated seconds per wall
//!    second, beside the one-process `simulate` loop on the same schedule.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use iceoryx2::prelude::*;
use skyloop_io::messages::{CommandMsg, SensorMsg};
use skyloop_io::shm::{latest, send, Link};

use skyloop_runtime::rt::{self, now_ns, sleep_until};
use skyloop_runtime::schedule::Schedule;
use skyloop_runtime::timing::{Hist, Stats};

/// Arguments of `skyloop bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Cycles of the wake-up latency comparison (1 ms each).
    #[arg(long, default_value_t = 20_000)]
    pub wake_cycles: u64,
    /// SCHED_FIFO priority of both loops.
    #[arg(long, default_value_t = 80)]
    pub priority: u8,
    /// Round trips of the IPC comparison.
    #[arg(long, default_value_t = 50_000)]
    pub round_trips: u64,
    /// Schedule of the lockstep throughput run.
    #[arg(long, default_value = "schedules/ride_grade_b_80kmh.toml")]
    pub schedule: PathBuf,
    /// Only these parts (wake, ipc, lockstep, can); all but can by default.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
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
    /// Round trips to answer.
    #[arg(long)]
    pub count: u64,
    /// Schedule (CAN layout) for the CAN kinds.
    #[arg(long)]
    pub schedule: Option<PathBuf>,
    /// CAN interface for the CAN kinds.
    #[arg(long, default_value = "vcan0")]
    pub can_iface: String,
}

fn wanted(args: &BenchArgs, part: &str) -> bool {
    (args.only.is_empty() && part != "can") || args.only.iter().any(|p| p == part)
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

/// Runs the command.
pub fn run(args: &BenchArgs) -> Result<()> {
    if wanted(args, "wake") {
        bench_wake(args)?;
    }
    if wanted(args, "ipc") {
        bench_ipc(args)?;
    }
    if wanted(args, "lockstep") {
        bench_lockstep(args)?;
    }
    if wanted(args, "can") {
        bench_can(args)?;
    }
    Ok(())
}

fn spawn_can_echo(kind: &str, args: &BenchArgs) -> Result<Child> {
    let exe = std::env::current_exe()?;
    Command::new(exe)
        .args(["bench-echo", "--kind", kind, "--run-id", "can", "--count", &args.round_trips.to_string(), "--can-iface", &args.can_iface])
        .arg("--schedule")
        .arg(&args.schedule)
        .stdin(Stdio::null())
        .spawn()
        .context("cannot start the echo process")
}

fn bench_can(args: &BenchArgs) -> Result<()> {
    use skyloop_runtime::node::bus::{FromBus, PlantCan};
    use skyloop_io::can::socket::CanPort;
    let schedule = Schedule::load(&args.schedule)?;
    let fd = schedule.can.layout.is_fd();
    let n = args.round_trips;
    let (frames_out, bytes) = if fd { (1, 64) } else { (5, 8) };
    let place = if std::env::var_os("SKYLOOP_IN_VM").is_some() { "in the qemu guest (software emulation)" } else { "on this host" };
    println!("CAN round trip on {} {place}, {n} trips: {frames_out} x {bytes} B out, 1 x {bytes} B back", args.can_iface);
    // skyloop's frames: DBC packing, E2E, the plant's and controller's code paths.
    let mut plant = PlantCan::open(&args.can_iface, &schedule)?;
    let mut child = spawn_can_echo("can", args)?;
    std::thread::sleep(Duration::from_millis(500));
    let mut ours = Hist::new();
    let msg = SensorMsg { cycle: 0, published_ns: 0, time_s: 0.0, values: [0.0; 14], valid: (1 << 14) - 1, alive_counter: 0, reserved: [0; 3] };
    for k in 0..n + 100 {
        let t0 = now_ns();
        plant.send_sensor(k, &SensorMsg { cycle: k, ..msg });
        let deadline = t0 + 1_000_000_000;
        loop {
            if let Some(FromBus::Command(c)) = plant.poll() {
                if c.cycle == k {
                    break;
                }
            }
            if now_ns() > deadline {
                let _ = child.kill();
                bail!("no CAN echo for trip {k} within 1 s");
            }
            std::hint::spin_loop();
        }
        if k >= 100 {
            ours.record_ns((now_ns() - t0) as i64);
        }
    }
    let _ = child.wait();
    drop(plant);
    // Raw CAN_RAW frames of the same sizes and count.
    let port = CanPort::open(&args.can_iface)?;
    let mut child = spawn_can_echo("can-raw", args)?;
    std::thread::sleep(Duration::from_millis(500));
    let mut raw = Hist::new();
    let mut data = [0u8; 64];
    for k in 0..n + 100 {
        data[..8].copy_from_slice(&k.to_le_bytes());
        let t0 = now_ns();
        for f in 0..frames_out {
            port.send(0x300 + f as u16, &data[..bytes], fd)?;
        }
        let deadline = t0 + 1_000_000_000;
        loop {
            if let Some(r) = port.recv() {
                if r.id == 0x380 && r.data[..8] == k.to_le_bytes() {
                    break;
                }
            }
            if now_ns() > deadline {
                let _ = child.kill();
                bail!("no raw CAN echo for trip {k} within 1 s");
            }
            std::hint::spin_loop();
        }
        if k >= 100 {
            raw.record_ns((now_ns() - t0) as i64);
        }
    }
    let _ = child.wait();
    let (o, r) = (ours.stats_us(), raw.stats_us());
    println!("  skyloop frames:   {}", stats_line(&o));
    println!("  raw CAN_RAW echo: {}", stats_line(&r));
    ratio_row("  CAN round trip, skyloop / raw", &o, &r);
    Ok(())
}

fn bench_wake(args: &BenchArgs) -> Result<()> {
    let n = args.wake_cycles;
    println!("wake-up latency, {n} cycles at 1 kHz, SCHED_FIFO {} (skyloop, then cyclictest -m -p {} -i 1000)", args.priority, args.priority);
    let prio = args.priority;
    let ours = std::thread::spawn(move || {
        let setup = rt::make_realtime(prio, None);
        let mut h = Hist::new();
        let mut planned = now_ns() + 10_000_000;
        for _ in 0..n {
            sleep_until(planned);
            h.record_ns(now_ns() as i64 - planned as i64);
            planned += 1_000_000;
        }
        (h.stats_us(), setup.policy)
    })
    .join()
    .map_err(|_| anyhow::anyhow!("the wake-up loop panicked"))?;
    let out = Command::new("cyclictest")
        .args(["-m", "-p", &prio.to_string(), "-i", "1000", "-l", &n.to_string(), "-h", "20000", "-q"])
        .output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        Ok(o) => bail!("cyclictest failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => bail!("cyclictest not found ({e}): install Debian's rt-tests (apt-get install rt-tests)"),
    };
    let base = cyclictest_stats(&String::from_utf8_lossy(&out.stdout));
    println!("  skyloop ({}): {}", ours.1, stats_line(&ours.0));
    println!("  cyclictest:            {}", stats_line(&base));
    ratio_row("  wake-up latency, skyloop / cyclictest", &ours.0, &base);
    Ok(())
}

fn stats_line(s: &Stats) -> String {
    format!("p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us", s.p50, s.p99, s.p999, s.max)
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

fn spawn_echo(kind: &str, run_id: &str, count: u64) -> Result<Child> {
    let exe = std::env::current_exe()?;
    Command::new(exe)
        .args(["bench-echo", "--kind", kind, "--run-id", run_id, "--count", &count.to_string()])
        .stdin(Stdio::null())
        .spawn()
        .context("cannot start the echo process")
}

const SENSOR_BYTES: usize = std::mem::size_of::<SensorMsg>();
const COMMAND_BYTES: usize = std::mem::size_of::<CommandMsg>();

fn raw_service<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>> {
    let sname: ServiceName = name.try_into().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    node.service_builder(&sname).publish_subscribe::<T>().open_or_create().map_err(|e| anyhow::anyhow!("{name}: {e:?}"))
}

fn bench_ipc(args: &BenchArgs) -> Result<()> {
    set_log_level(LogLevel::Error);
    let n = args.round_trips;
    println!("round trip over shared memory, {n} trips, two busy-polling processes, {SENSOR_BYTES} B out and {COMMAND_BYTES} B back");
    // skyloop's services and types.
    let run_id = format!("bench-{}", std::process::id());
    let link = Link::open(&run_id, "skyloop-bench")?;
    let ports = link.plant_ports()?;
    let mut child = spawn_echo("skyloop", &run_id, n)?;
    let mut ours = Hist::new();
    let mut msg = SensorMsg { cycle: 0, published_ns: 0, time_s: 0.0, values: [0.0; 14], valid: 0, alive_counter: 0, reserved: [0; 3] };
    std::thread::sleep(Duration::from_millis(300));
    for k in 0..n + 1000 {
        msg.cycle = k;
        let t0 = now_ns();
        let deadline = t0 + 1_000_000_000;
        send(&ports.sensor, msg).map_err(anyhow::Error::msg)?;
        loop {
            if let Some(c) = latest(&ports.command) {
                if c.cycle == k {
                    break;
                }
            }
            if now_ns() > deadline {
                let _ = child.kill();
                bail!("no echo for trip {k} within 1 s");
            }
            std::hint::spin_loop();
        }
        if k >= 1000 {
            ours.record_ns((now_ns() - t0) as i64);
        }
    }
    let _ = child.wait();
    // Raw iceoryx2 with the same payload sizes and default service settings.
    let node = NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let ping = raw_service::<[u8; SENSOR_BYTES]>(&node, &format!("skyloop-bench-raw/{run_id}/ping"))?.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let pong = raw_service::<[u8; COMMAND_BYTES]>(&node, &format!("skyloop-bench-raw/{run_id}/pong"))?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut child = spawn_echo("raw", &run_id, n)?;
    std::thread::sleep(Duration::from_millis(300));
    let mut raw = Hist::new();
    let mut payload = [0u8; SENSOR_BYTES];
    for k in 0..n + 1000 {
        payload[..8].copy_from_slice(&k.to_le_bytes());
        let t0 = now_ns();
        let deadline = t0 + 1_000_000_000;
        ping.send_copy(payload).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        loop {
            if let Ok(Some(s)) = pong.receive() {
                if s[..8] == k.to_le_bytes() {
                    break;
                }
            }
            if now_ns() > deadline {
                let _ = child.kill();
                bail!("no raw echo for trip {k} within 1 s");
            }
            std::hint::spin_loop();
        }
        if k >= 1000 {
            raw.record_ns((now_ns() - t0) as i64);
        }
    }
    let _ = child.wait();
    let (o, r) = (ours.stats_us(), raw.stats_us());
    println!("  skyloop services: {}", stats_line(&o));
    println!("  raw iceoryx2:     {}", stats_line(&r));
    ratio_row("  round trip, skyloop / raw", &o, &r);
    Ok(())
}

/// The echo side of the IPC comparison.
pub fn echo(args: &EchoArgs) -> Result<()> {
    let n = args.count + 1000;
    match args.kind {
        EchoKind::Skyloop => {
            let link = Link::open(&args.run_id, "skyloop-bench-echo")?;
            let ports = link.controller_ports()?;
            let mut answered = 0;
            let mut last = u64::MAX;
            let give_up = Instant::now() + Duration::from_secs(120);
            while answered < n && Instant::now() < give_up {
                if let Some(m) = latest(&ports.sensor) {
                    if m.cycle != last {
                        last = m.cycle;
                        let c = CommandMsg { cycle: m.cycle, sensor_published_ns: 0, sent_ns: 0, wake_latency_ns: 0, exec_ns: 0, task_cycle: 0, current_cmd_a: [0.0; 4], desired_force_n: [0.0; 4], gains: [0.0; 6], failsafe: 0, reserved: [0; 7] };
                        send(&ports.command, c).map_err(anyhow::Error::msg)?;
                        answered += 1;
                    }
                }
                std::hint::spin_loop();
            }
        }
        EchoKind::Can => {
            use skyloop_runtime::node::bus::ControllerCan;
            let schedule = Schedule::load(args.schedule.as_deref().context("--schedule")?)?;
            let mut ctl = ControllerCan::open(&args.can_iface, &schedule)?;
            let mut answered = 0;
            let give_up = Instant::now() + Duration::from_secs(300);
            while answered < args.count + 100 && Instant::now() < give_up {
                if let Some(f) = ctl.poll() {
                    ctl.send(f.cycle, &[0.5; 4], 0);
                    answered += 1;
                }
                std::hint::spin_loop();
            }
        }
        EchoKind::CanRaw => {
            use skyloop_io::can::socket::CanPort;
            let schedule = Schedule::load(args.schedule.as_deref().context("--schedule")?)?;
            let fd = schedule.can.layout.is_fd();
            let (frames_in, bytes) = if fd { (1, 64) } else { (5, 8) };
            let port = CanPort::open(&args.can_iface)?;
            let mut answered = 0;
            let mut seen = 0;
            let give_up = Instant::now() + Duration::from_secs(300);
            let mut reply = [0u8; 64];
            while answered < args.count + 100 && Instant::now() < give_up {
                if let Some(r) = port.recv() {
                    if (0x300..0x305).contains(&r.id) {
                        seen += 1;
                        if seen == frames_in {
                            seen = 0;
                            reply[..8].copy_from_slice(&r.data[..8]);
                            port.send(0x380, &reply[..bytes], fd)?;
                            answered += 1;
                        }
                    }
                }
                std::hint::spin_loop();
            }
        }
        EchoKind::Raw => {
            set_log_level(LogLevel::Error);
            let node = NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let ping = raw_service::<[u8; SENSOR_BYTES]>(&node, &format!("skyloop-bench-raw/{}/ping", args.run_id))?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let pong = raw_service::<[u8; COMMAND_BYTES]>(&node, &format!("skyloop-bench-raw/{}/pong", args.run_id))?.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let mut answered = 0;
            let give_up = Instant::now() + Duration::from_secs(120);
            let mut reply = [0u8; COMMAND_BYTES];
            while answered < n && Instant::now() < give_up {
                if let Ok(Some(s)) = ping.receive() {
                    reply[..8].copy_from_slice(&s[..8]);
                    pong.send_copy(reply).map_err(|e| anyhow::anyhow!("{e:?}"))?;
                    answered += 1;
                }
                std::hint::spin_loop();
            }
        }
    }
    Ok(())
}

fn bench_lockstep(args: &BenchArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    println!("lockstep throughput, {} ({} s simulated)", schedule.name, schedule.duration_s);
    let started = Instant::now();
    let _ = skyloop_runtime::closed_loop::simulate(&schedule, schedule.controller, None);
    let one_process = schedule.duration_s / started.elapsed().as_secs_f64();
    let out = std::env::temp_dir().join(format!("skyloop-bench-{}", std::process::id()));
    let exe = std::env::current_exe()?;
    let o = Command::new(exe)
        .args(["run", args.schedule.to_str().unwrap_or(""), "--mode", "lockstep", "--out", out.to_str().unwrap_or("")])
        .output()
        .context("cannot start skyloop run")?;
    if !o.status.success() {
        bail!("the lockstep run failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let plant: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("plant.json"))?)?;
    let loop_s = plant["loop_wall_s"].as_f64().unwrap_or(f64::NAN);
    let two_process = schedule.duration_s / loop_s;
    println!("  two processes, lockstep: {two_process:.0}x real time (plant loop {loop_s:.2} s, recording on)");
    println!("  one process, simulate:   {one_process:.0}x real time");
    println!("  goal: at least 50x real time: {}", if two_process >= 50.0 { "met" } else { "missed" });
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}

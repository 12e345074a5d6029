//! The `ipc` part: a round trip over skyloop's shared-memory services and
//! message types against a raw iceoryx2 ping-pong with the same payload sizes,
//! and the time- against frame-triggered controller in realtime runs.

use std::process::Command;

use anyhow::{bail, Context, Result};
use iceoryx2::prelude::*;
use skyloop_io::shm::{latest, send, ControllerPorts, Link, PlantPorts};
use skyloop_runtime::timing::Stats;

use super::trips::{command, round_trips, sensor, serve, spawn_echo, Answer, Echo, Pinger, COMMAND_BYTES, SENSOR_BYTES};
use super::{ratio_row, stats_line, BenchArgs, EchoArgs};

pub(super) struct SkyloopShm(PlantPorts);

impl Pinger for SkyloopShm {
    fn send(&mut self, k: u64) -> Result<()> {
        send(&self.0.sensor, sensor(k)).map_err(anyhow::Error::msg)
    }
    fn poll(&mut self) -> Option<Answer> {
        latest(&self.0.command).map(|c| Answer::Trip(c.cycle))
    }
}

pub(super) type RawPub<const N: usize> = iceoryx2::port::publisher::Publisher<ipc::Service, [u8; N], ()>;
pub(super) type RawSub<const N: usize> = iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8; N], ()>;

pub(super) struct RawShm {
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

pub(super) fn raw_service<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>> {
    let sname: ServiceName = name.try_into().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    node.service_builder(&sname).publish_subscribe::<T>().open_or_create().map_err(|e| anyhow::anyhow!("{name}: {e:?}"))
}

pub(super) fn raw_node() -> Result<Node<ipc::Service>> {
    set_log_level(LogLevel::Error);
    NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().map_err(|e| anyhow::anyhow!("{e:?}"))
}

pub(super) fn bench(args: &BenchArgs) -> Result<()> {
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
pub(super) fn triggers(args: &BenchArgs, raw: &Stats) -> Result<()> {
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

pub(super) struct SkyloopShmEcho {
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

pub(super) struct RawShmEcho {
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

/// The echo of skyloop's services.
pub(super) fn echo_skyloop(args: &EchoArgs) -> Result<()> {
    let link = Link::open(&args.run_id, "skyloop-bench-echo")?;
    serve(&mut SkyloopShmEcho { ports: link.controller_ports()?, last: None })
}

/// The echo of the raw ping-pong.
pub(super) fn echo_raw(args: &EchoArgs) -> Result<()> {
    let node = raw_node()?;
    let ping = raw_service::<[u8; SENSOR_BYTES]>(&node, &format!("skyloop-bench-raw/{}/ping", args.run_id))?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let pong = raw_service::<[u8; COMMAND_BYTES]>(&node, &format!("skyloop-bench-raw/{}/pong", args.run_id))?.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    serve(&mut RawShmEcho { ping, pong })
}

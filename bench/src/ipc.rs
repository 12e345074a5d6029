//! Shared memory: a round trip over skyloop's services and message types
//! against a raw iceoryx2 ping-pong with the same payload sizes, and the
//! time- against frame-triggered controller in realtime runs.

use std::process::Command;

use super::{fail, Result};
use iceoryx2::prelude::*;
use skyloop_io::shm::{latest, send, ControllerPorts, Link, PlantPorts};

use super::trips::{
    command, round_trips, sensor, serve, spawn_echo, Answer, Echo, Pinger, COMMAND_BYTES,
    SENSOR_BYTES,
};
use super::{EchoKind, Pair, Setup};

pub(super) struct SkyloopShm(PlantPorts);

impl Pinger for SkyloopShm {
    fn send(&mut self, k: u64) -> Result<()> {
        send(&self.0.sensor, sensor(k)).map_err(|e| fail!("{e}"))
    }
    fn poll(&mut self) -> Option<Answer> {
        latest(&self.0.command).map(|c| Answer::Trip(c.cycle))
    }
}

pub(super) type RawPub<const N: usize> =
    iceoryx2::port::publisher::Publisher<ipc::Service, [u8; N], ()>;
pub(super) type RawSub<const N: usize> =
    iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8; N], ()>;

pub(super) struct RawShm {
    ping: RawPub<SENSOR_BYTES>,
    pong: RawSub<COMMAND_BYTES>,
}

impl Pinger for RawShm {
    fn send(&mut self, k: u64) -> Result<()> {
        let mut payload = [0u8; SENSOR_BYTES];
        payload[..8].copy_from_slice(&k.to_le_bytes());
        self.ping
            .send_copy(payload)
            .map(|_| ())
            .map_err(|e| fail!("{e:?}"))
    }
    fn poll(&mut self) -> Option<Answer> {
        match self.pong.receive() {
            Ok(Some(s)) => Some(Answer::Trip(u64::from_le_bytes(
                s[..8].try_into().unwrap_or_default(),
            ))),
            _ => None,
        }
    }
}

pub(super) fn raw_service<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>> {
    let sname: ServiceName = name.try_into().map_err(|e| fail!("{e:?}"))?;
    node.service_builder(&sname)
        .publish_subscribe::<T>()
        .open_or_create()
        .map_err(|e| fail!("{name}: {e:?}"))
}

pub(super) fn raw_node() -> Result<Node<ipc::Service>> {
    set_log_level(LogLevel::Error);
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| fail!("{e:?}"))
}

/// `n` round trips over skyloop's services, then as many over raw iceoryx2.
pub fn round_trips_shm(setup: &Setup, n: u64) -> Result<Pair> {
    let run_id = format!("bench-{}", std::process::id());
    let link = Link::open(&run_id, "skyloop-bench")?;
    let mut echo = spawn_echo(EchoKind::Skyloop, &run_id, setup)?;
    let ours = round_trips(
        "skyloop services",
        &mut SkyloopShm(link.plant_ports()?),
        &mut echo,
        n,
        1000,
    )?
    .stats_us();
    let node = raw_node()?;
    let ping =
        raw_service::<[u8; SENSOR_BYTES]>(&node, &format!("skyloop-bench-raw/{run_id}/ping"))?
            .publisher_builder()
            .create()
            .map_err(|e| fail!("{e:?}"))?;
    let pong =
        raw_service::<[u8; COMMAND_BYTES]>(&node, &format!("skyloop-bench-raw/{run_id}/pong"))?
            .subscriber_builder()
            .create()
            .map_err(|e| fail!("{e:?}"))?;
    let mut echo = spawn_echo(EchoKind::Raw, &run_id, setup)?;
    let raw = round_trips(
        "raw iceoryx2",
        &mut RawShm { ping, pong },
        &mut echo,
        n,
        1000,
    )?
    .stats_us();
    Ok(Pair { ours, raw })
}

/// The payload sizes of a shared-memory round trip: out, back (B).
pub const SHM_BYTES: (usize, usize) = (SENSOR_BYTES, COMMAND_BYTES);

/// A realtime run's end-to-end latency and each node's CPU share.
#[derive(Debug, Clone)]
pub struct TriggerRun {
    /// How the controller was woken.
    pub name: &'static str,
    /// End-to-end latency, frame publication to command take-up (us).
    pub e2e_p50_us: f64,
    /// Its p99 (us).
    pub e2e_p99_us: f64,
    /// The controller's execution time p99 (us).
    pub controller_exec_p99_us: f64,
    /// The plant's CPU share of the loop's wall time (%).
    pub plant_cpu_pct: f64,
    /// The controller's (%).
    pub controller_cpu_pct: f64,
}

/// A 5 s realtime run of the schedule with a time-triggered controller (its
/// phase), then one with a frame-triggered controller.
pub fn trigger_runs(setup: &Setup) -> Result<[TriggerRun; 2]> {
    let out = std::env::temp_dir().join(format!("skyloop-bench-trigger-{}", std::process::id()));
    let mut runs = Vec::new();
    for (name, set) in [
        ("time-triggered (phase 200 us)", None),
        (
            "frame-triggered",
            Some(r#"realtime.task=[{name="controller",period_us=1000,trigger="frame"}]"#),
        ),
    ] {
        let mut cmd = Command::new(
            std::env::current_exe().map_err(|e| fail!("cannot find skyloop itself: {e}"))?,
        );
        cmd.arg("run")
            .arg(&setup.schedule)
            .args([
                "--mode",
                "realtime",
                "--duration-s",
                "5",
                "--set",
                "realtime.floor_s=0",
                "--record",
                "off",
                "--out",
            ])
            .arg(&out);
        if let Some(s) = set {
            cmd.args(["--set", s]);
        }
        let o = cmd
            .output()
            .map_err(|e| fail!("cannot start skyloop run: {e}"))?;
        if !o.status.success() {
            return Err(fail!(
                "the {name} run failed: {}",
                String::from_utf8_lossy(&o.stderr)
            ));
        }
        let (s, p, c) = (
            super::run_json(&out, "summary.json")?,
            super::run_json(&out, "plant.json")?,
            super::run_json(&out, "controller.json")?,
        );
        let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        let wall = num(&p["loop_wall_s"]);
        runs.push(TriggerRun {
            name,
            e2e_p50_us: num(&s["timing"]["e2e_latency_us"]["p50"]),
            e2e_p99_us: num(&s["timing"]["e2e_latency_us"]["p99"]),
            controller_exec_p99_us: num(&p["exec_controller_us"]["p99"]),
            plant_cpu_pct: num(&p["cpu_s"]) / wall * 100.0,
            controller_cpu_pct: num(&c["cpu_s"]) / wall * 100.0,
        });
    }
    let _ = std::fs::remove_dir_all(&out);
    runs.try_into().map_err(|_| fail!("two trigger runs"))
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
                send(&self.ports.command, command(m.cycle)).map_err(|e| fail!("{e}"))?;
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
                self.pong.send_copy(reply).map_err(|e| fail!("{e:?}"))?;
                Ok(true)
            }
            _ => Ok(false),
        }
    }
}

/// The echo of skyloop's services.
pub(super) fn echo_skyloop(run_id: &str) -> Result<()> {
    let link = Link::open(run_id, "skyloop-bench-echo")?;
    serve(&mut SkyloopShmEcho {
        ports: link.controller_ports()?,
        last: None,
    })
}

/// The echo of the raw ping-pong.
pub(super) fn echo_raw(run_id: &str) -> Result<()> {
    let node = raw_node()?;
    let ping =
        raw_service::<[u8; SENSOR_BYTES]>(&node, &format!("skyloop-bench-raw/{run_id}/ping"))?
            .subscriber_builder()
            .create()
            .map_err(|e| fail!("{e:?}"))?;
    let pong =
        raw_service::<[u8; COMMAND_BYTES]>(&node, &format!("skyloop-bench-raw/{run_id}/pong"))?
            .publisher_builder()
            .create()
            .map_err(|e| fail!("{e:?}"))?;
    serve(&mut RawShmEcho { ping, pong })
}

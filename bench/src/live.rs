//! The live view's cost to the loop: alternating pairs of realtime runs of
//! the schedule, recording on in both, one with no viewer and one with the
//! live view served and a viewer subscribed to every topic (a WebSocket
//! client in a thread of this process, `tungstenite`, subprotocol
//! `foxglove.sdk.v1`); with XCP, also an XCP master sampling every
//! measurement on the 1 ms event ([`super::xcp_master`]). Each run's plant
//! wake-up latency and CPU share.

use std::net::TcpStream;
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::Message;

use super::{fail, Result, Setup};

/// What one realtime run shows of the loop.
#[derive(Debug, Clone, Copy)]
pub struct LoopFigures {
    /// The plant's wake-up latency p50 (us).
    pub wake_p50_us: f64,
    /// Its p99 (us).
    pub wake_p99_us: f64,
    /// The plant process's CPU share of the loop's wall time, recorder and server included (%).
    pub plant_cpu_pct: f64,
}

/// One pair: without a viewer, then with one; and what the viewer received.
#[derive(Debug, Clone, Copy)]
pub struct LivePair {
    /// No live view.
    pub none: LoopFigures,
    /// The live view with a viewer on it.
    pub viewed: LoopFigures,
    /// Binary messages the viewer received.
    pub received: u64,
    /// DTOs the XCP master received (0 without one).
    pub dtos: u64,
}

/// `pairs` alternating pairs of `duration_s` realtime runs: none against a live viewer.
pub fn live_pairs(setup: &Setup, pairs: u64, duration_s: f64) -> Result<Vec<LivePair>> {
    watched_pairs(setup, pairs, duration_s, false)
}

/// `pairs` alternating pairs of `duration_s` realtime runs: none against a
/// live viewer, and an XCP master with DAQ on every 1 ms event where `xcp`.
pub fn watched_pairs(
    setup: &Setup,
    pairs: u64,
    duration_s: f64,
    xcp: bool,
) -> Result<Vec<LivePair>> {
    let out = std::env::temp_dir().join(format!("skyloop-bench-live-{}", std::process::id()));
    let mut all = Vec::new();
    for _ in 0..pairs {
        let none = run(setup, duration_s, None, None, &out)?;
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map_err(|e| fail!("no free port: {e}"))?
            .port();
        let xcp_port = match xcp {
            true => Some(
                std::net::UdpSocket::bind("127.0.0.1:0")
                    .and_then(|s| s.local_addr())
                    .map_err(|e| fail!("no free port: {e}"))?
                    .port(),
            ),
            false => None,
        };
        let (stop, received, dtos) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicU64::new(0)),
            Arc::new(AtomicU64::new(0)),
        );
        let viewer = {
            let (stop, received) = (stop.clone(), received.clone());
            std::thread::spawn(move || view(port, &stop, &received))
        };
        let master = xcp_port.map(|p| {
            let (stop, dtos) = (stop.clone(), dtos.clone());
            std::thread::spawn(move || super::xcp_master::sample(p, &stop, &dtos))
        });
        let viewed = run(setup, duration_s, Some(port), xcp_port, &out);
        stop.store(true, Ordering::Release);
        let seen = viewer
            .join()
            .map_err(|_| fail!("the viewer's thread panicked"))?;
        let sampled = master
            .map(|m| {
                m.join()
                    .map_err(|_| fail!("the XCP master's thread panicked"))
            })
            .transpose()?;
        let viewed = viewed?;
        seen?;
        sampled.transpose()?;
        all.push(LivePair {
            none,
            viewed,
            received: received.load(Ordering::Acquire),
            dtos: dtos.load(Ordering::Acquire),
        });
    }
    let _ = std::fs::remove_dir_all(&out);
    Ok(all)
}

fn run(
    setup: &Setup,
    duration_s: f64,
    live_port: Option<u16>,
    xcp_port: Option<u16>,
    out: &std::path::Path,
) -> Result<LoopFigures> {
    let mut cmd = Command::new(
        std::env::current_exe().map_err(|e| fail!("cannot find skyloop itself: {e}"))?,
    );
    cmd.arg("run")
        .arg(&setup.schedule)
        .args([
            "--mode",
            "realtime",
            "--duration-s",
            &duration_s.to_string(),
            "--set",
            "realtime.floor_s=0",
            "--record",
            "full",
            "--out",
        ])
        .arg(out);
    if let Some(p) = live_port {
        cmd.args(["--live", &format!("127.0.0.1:{p}")]);
    }
    if let Some(p) = xcp_port {
        cmd.args(["--xcp", &format!("127.0.0.1:{p}")]);
    }
    let o = cmd
        .output()
        .map_err(|e| fail!("cannot start skyloop run: {e}"))?;
    if !o.status.success() {
        return Err(fail!(
            "a live-bench run failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let (s, p) = (
        super::run_json(out, "summary.json")?,
        super::run_json(out, "plant.json")?,
    );
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    Ok(LoopFigures {
        wake_p50_us: num(&s["timing"]["wake_latency_us"]["p50"]),
        wake_p99_us: num(&s["timing"]["wake_latency_us"]["p99"]),
        plant_cpu_pct: num(&p["cpu_s"]) / num(&p["loop_wall_s"]) * 100.0,
    })
}

/// A viewer: connects (trying until the server is up), subscribes to every
/// channel advertised, and counts the binary messages until `stop`.
fn view(port: u16, stop: &AtomicBool, received: &AtomicU64) -> Result<()> {
    let started = Instant::now();
    let mut ws = loop {
        let mut req = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .map_err(|e| fail!("viewer: {e}"))?;
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            "foxglove.sdk.v1"
                .parse()
                .map_err(|_| fail!("viewer: a header"))?,
        );
        match tungstenite::connect(req) {
            Ok((ws, _)) => break ws,
            Err(_)
                if !stop.load(Ordering::Acquire) && started.elapsed() < Duration::from_secs(30) =>
            {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => {
                return Err(fail!(
                    "viewer: cannot connect to the live view on port {port}: {e}"
                ))
            }
        }
    };
    if let MaybeTlsStream::Plain(s) = ws.get_mut() {
        let _ = TcpStream::set_read_timeout(s, Some(Duration::from_millis(100)));
    }
    let mut next_sub = 1u32;
    while !stop.load(Ordering::Acquire) {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let m: serde_json::Value = serde_json::from_str(t.as_str()).unwrap_or_default();
                if m["op"] == "advertise" {
                    let subs: Vec<serde_json::Value> = m["channels"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .map(|c| {
                            next_sub += 1;
                            serde_json::json!({"id": next_sub, "channelId": c["id"]})
                        })
                        .collect();
                    ws.send(Message::text(
                        serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string(),
                    ))
                    .map_err(|e| fail!("viewer: {e}"))?;
                }
            }
            Ok(Message::Binary(_)) => {
                received.fetch_add(1, Ordering::Relaxed);
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            // The run ended and took the server with it.
            Err(_) => break,
        }
    }
    Ok(())
}

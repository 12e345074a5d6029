//! The live view: `skyloop run --live HOST:PORT` serves the run's topics over
//! the Foxglove WebSocket protocol. A third-party viewer (`live_client.py`,
//! Python `websockets` and `protobuf`) receives the server's info and every
//! topic's advertisement, subscribes, and decodes the messages with the
//! advertised descriptors; they arrive at the asked rate and are, byte for
//! byte, the recording's messages of their cycles. A viewer that stalls or
//! leaves changes nothing in the loop.

mod common;

use common::{scratch, skyloop_command, summary};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;

use serde_json::Value;

/// Real-time runs share two cores: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn tests_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests")
}

fn schedule() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/ride_grade_b_80kmh.toml")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A port nobody listens on now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A run (`skyloop run SCHEDULE` with `args`) with a live view on `port` and
/// a viewer on it for `seconds`; the viewer's record.
fn run_with_viewer(args: &[&str], port: u16, seconds: &str, stall: bool, out: &Path) -> Value {
    let listen = format!("127.0.0.1:{port}");
    let mut run = skyloop_command(
        &[
            &[
                "run",
                schedule().to_str().unwrap(),
                "--live",
                &listen,
                "--out",
                out.to_str().unwrap(),
            ],
            args,
        ]
        .concat(),
    )
    .spawn()
    .expect("skyloop runs");
    let seen = out.with_extension("viewer.json");
    let mut viewer = Command::new("python3");
    viewer
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(tests_dir().join("live_client.py"))
        .arg(port.to_string())
        .arg(seconds)
        .arg(&seen);
    if stall {
        viewer.arg("--stall");
    }
    let v = viewer.output().expect("python3 runs");
    let status = run.wait().unwrap();
    assert!(
        v.status.success(),
        "live_client.py: {}",
        String::from_utf8_lossy(&v.stderr)
    );
    assert!(status.success(), "skyloop run with --live failed: {status}");
    serde_json::from_str(&std::fs::read_to_string(&seen).unwrap()).unwrap()
}

/// The recording's `topic` messages by cycle, as hex of their bytes (the Python mcap reader).
fn recorded(mcap: &Path, topic: &str) -> std::collections::HashMap<u64, String> {
    let script = r#"
import json, sys
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
out = {}
with open(sys.argv[1], "rb") as f:
    for _, _, message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=[sys.argv[2]]):
        out[decoded.cycle] = message.data.hex()
print(json.dumps(out))
"#;
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(mcap)
        .arg(topic)
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: std::collections::HashMap<String, String> = serde_json::from_slice(&o.stdout).unwrap();
    m.into_iter()
        .map(|(k, v)| (k.parse().unwrap(), v))
        .collect()
}

#[test]
fn a_foxglove_viewer_sees_every_topic_live_at_its_rate_with_the_recordings_bytes() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = scratch("realtime");
    let v = run_with_viewer(
        &["--mode", "realtime", "--duration-s", "8"],
        free_port(),
        "5",
        false,
        &out,
    );
    assert_eq!(v["server_info"]["op"], "serverInfo", "{}", v["server_info"]);
    let mut topics: Vec<&str> = v["advertised"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            "/controller/command",
            "/plant/sensors",
            "/plant/state",
            "/plant/take_up",
            "/timing"
        ]
    );
    for c in v["advertised"].as_array().unwrap() {
        assert_eq!(
            (c["encoding"].as_str(), c["schemaEncoding"].as_str()),
            (Some("protobuf"), Some("protobuf")),
            "{c}"
        );
    }
    // The rate to the viewer: 50 a second by default, within 10 %.
    let timing = v["messages"]["/timing"]
        .as_array()
        .expect("/timing messages");
    let span_s = timing.last().unwrap()["t"].as_f64().unwrap() - timing[0]["t"].as_f64().unwrap();
    let rate = (timing.len() - 1) as f64 / span_s;
    eprintln!(
        "live: {} /timing messages over {span_s:.2} s: {rate:.1} per second",
        timing.len()
    );
    assert!(
        (45.0..=55.0).contains(&rate),
        "{rate} messages a second, asked 50"
    );
    // What the viewer got is what the recording has for those cycles, byte for byte.
    for topic in ["/plant/state", "/timing", "/plant/sensors"] {
        let file = recorded(&out.join("run.mcap"), topic);
        let got = v["messages"][topic].as_array().unwrap();
        assert!(got.len() > 100, "{topic}: {} messages", got.len());
        for m in got {
            let cycle = m["cycle"].as_u64().unwrap();
            assert_eq!(
                file.get(&cycle),
                m["hex"].as_str().map(str::to_string).as_ref(),
                "{topic} cycle {cycle}"
            );
        }
    }
    let live = &summary(&out)["recording"]["live"];
    assert!(
        live["sent"].as_u64().unwrap() > 300 && live["rate_hz"] == 50.0,
        "{live}"
    );
}

#[test]
fn viewers_that_stall_or_leave_change_nothing_in_the_loop() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // Five minutes of lockstep: seconds of wall time here, long enough for a viewer to join.
    let long = ["--mode", "lockstep", "--set", "duration_s=300"];
    let plain = scratch("plain");
    ok(&skyloop_command(
        &[
            &[
                "run",
                schedule().to_str().unwrap(),
                "--out",
                plain.to_str().unwrap(),
            ],
            &long[..],
        ]
        .concat(),
    )
    .output()
    .unwrap());
    for (name, seconds, stall) in [("stalled", "6", true), ("left", "0.2", false)] {
        let out = scratch(name);
        let v = run_with_viewer(&long, free_port(), seconds, stall, &out);
        assert!(
            !v["messages"].as_object().unwrap().is_empty(),
            "{name}: the viewer got nothing"
        );
        assert_eq!(
            summary(&out)["ride"],
            summary(&plain)["ride"],
            "{name}: the ride changed with a viewer"
        );
        assert_eq!(summary(&out)["recording"]["dropped"], 0, "{name}");
    }
}

#[test]
fn a_live_view_without_a_recording_or_with_a_bad_address_is_refused() {
    let s = schedule();
    for (args, want) in [
        (vec!["--live", "127.0.0.1:8765", "--record", "off"], "key `live.listen`: the live view is fed from the recorder's queue: record.mode must be full or preview"),
        (vec!["--live", "nowhere"], "key `live.listen`: `nowhere`: write HOST:PORT"),
        (vec!["--set", "live.rate_hz=5000", "--live", "127.0.0.1:8765"], "key `live.rate_hz`: must lie in [0.1, 1000]"),
    ] {
        let out = scratch("refused");
        let o = skyloop_command(&[&["run", s.to_str().unwrap(), "--mode", "lockstep", "--out", out.to_str().unwrap()], args.as_slice()].concat()).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.code() == Some(2) && e.contains(want), "{args:?}: {e}");
    }
}

//! The CAN link on a real SocketCAN interface (vcan0): the closed loop over
//! classic CAN and CAN FD, every bus fault detected with the fail-safe engaged
//! and released, lockstep deterministic whatever the controller or the bus
//! does, realtime runs that replay bit for bit, errors that name the
//! interface, and frames that candump records and cantools decodes with
//! `io/dbc/skyloop.dbc` to the values `run.mcap` holds, and which the
//! recording's own `/can/frames` holds too.
//!
//! Every test is named `vcan_*`. `scripts/test` runs them through
//! `scripts/vcan-test` (directly where the kernel has vcan, in a micro-VM
//! otherwise). Without vcan0 they fail under `CI=true` and say why elsewhere.

mod common;

use common::{schedules, scratch_kept, skyloop};

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::Value;

fn vcan_ready() -> bool {
    if Path::new("/sys/class/net/vcan0").exists() {
        return true;
    }
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("vcan0 does not exist and CI=true: vcan tests must run (use scripts/vcan-test)");
    }
    eprintln!("vcan0 does not exist: run these tests with scripts/vcan-test");
    false
}

/// A variant of a shipped schedule in a writable folder; its parameter paths are
/// made absolute, since the source tree may be read-only here.
fn variant(base: &str, name: &str, extra: &str) -> PathBuf {
    let dir = schedules();
    let text = std::fs::read_to_string(dir.join(base))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", dir.display()));
    let path = scratch_kept(name).join("schedule.toml");
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
}

fn run_can(schedule: &Path, duration: &str, out: &Path) -> Value {
    run_can_in(schedule, "lockstep", duration, out)
}

/// `skyloop run` of `schedule` over CAN on vcan0, not yet started.
fn run_can_command(schedule: &Path, mode: &str, duration: &str, out: &Path) -> Command {
    common::skyloop_command(&[
        "run",
        schedule.to_str().unwrap(),
        "--transport",
        "can",
        "--can-iface",
        "vcan0",
        "--mode",
        mode,
        "--duration-s",
        duration,
        "--out",
        out.to_str().unwrap(),
    ])
}

fn run_can_in(schedule: &Path, mode: &str, duration: &str, out: &Path) -> Value {
    let o = run_can_command(schedule, mode, duration, out)
        .output()
        .expect("skyloop runs");
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// `skyloop replay DIR`: it must say the replay equals the run.
fn replays_bit_for_bit(dir: &Path) {
    let o = skyloop(&["replay", dir.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("equals the run bit for bit"),
        "{text}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Waits until the plant of the run in `out` has stepped `cycles` cycles (its
/// decision file says so), then returns the controller's pid.
fn controller_pid_once_running(out: &Path, cycles: usize) -> u64 {
    let until = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while std::time::Instant::now() < until {
        let running =
            skyloop_runtime::decisions::read::<skyloop_runtime::decisions::PlantDecision>(
                &out.join("plant.decisions"),
            )
            .map(|d| d.len() >= cycles)
            .unwrap_or(false);
        if running {
            let p: Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("pids.json")).unwrap())
                    .unwrap();
            return p["controller"].as_u64().unwrap();
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    panic!("the run in {} did not reach cycle {cycles}", out.display());
}

/// Runs a Python script with `args` and, last, the folder of `mcap_rows.py`.
fn python(script: &str, args: &[&str]) -> String {
    let o = Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg("-c")
        .arg(script)
        .args(args)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests"))
        .output()
        .expect("python3");
    assert!(
        o.status.success(),
        "python: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `/controller/command` rows of a recording: (cycle, controller fail-safe code, plant fail-safe).
fn command_rows(mcap: &Path) -> Vec<(u64, u64, bool)> {
    let out = python(
        r#"
import json, sys
sys.path.insert(0, sys.argv[-1])
from mcap_rows import rows
for _, _, d in rows(sys.argv[1], ["/controller/command"]):
    print(d["cycle"], d["controller_failsafe"], int(d["plant_failsafe"]))
"#,
        &[mcap.to_str().unwrap()],
    );
    out.lines()
        .map(|l| {
            let v: Vec<u64> = l.split(' ').map(|x| x.parse().unwrap()).collect();
            (v[0], v[1], v[2] == 1)
        })
        .collect()
}

#[test]
fn vcan_closed_loop_over_classic_and_fd_is_clean() {
    if !vcan_ready() {
        return;
    }
    let shm_dir = scratch_kept("shm");
    let o = skyloop(&[
        "run",
        schedules()
            .join("ride_grade_b_80kmh.toml")
            .to_str()
            .unwrap(),
        "--mode",
        "lockstep",
        "--duration-s",
        "2",
        "--out",
        shm_dir.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let shm: Value =
        serde_json::from_str(&std::fs::read_to_string(shm_dir.join("summary.json")).unwrap())
            .unwrap();
    for layout in ["classic", "fd"] {
        let schedule = variant(
            "ride_grade_b_80kmh.toml",
            layout,
            &format!("[can]\nlayout = \"{layout}\"\n"),
        );
        let s = run_can(&schedule, "2", &scratch_kept(&format!("loop_{layout}")));
        assert_eq!(s["transport"], "can");
        assert_eq!(s["degraded"], false, "{s}");
        let can = &s["can"];
        assert_eq!(can["plant"]["ok"], 2000, "{can}");
        let per_frame = if layout == "fd" { 1 } else { 5 };
        assert_eq!(can["controller"]["ok"], 2000 * per_frame, "{can}");
        for side in ["plant", "controller"] {
            for k in ["corrupt", "repeated", "lost", "stale", "refused"] {
                assert_eq!(can[side][k], 0, "{side}.{k}: {can}");
            }
        }
        // Quantised to the DBC's resolutions, the ride is the shared-memory ride within 2 %.
        let (a, b) = (
            s["ride"]["body_accel_wk_rms_mps2"].as_f64().unwrap(),
            shm["ride"]["body_accel_wk_rms_mps2"].as_f64().unwrap(),
        );
        eprintln!(
            "{layout}: Wk rms over CAN {a:.5}, over shared memory {b:.5}; bus load {:.1} %",
            can["bus_load"].as_f64().unwrap() * 100.0
        );
        assert!((a / b - 1.0).abs() < 0.02, "{a} vs {b}");
    }
}

#[test]
fn vcan_every_bus_fault_is_detected_and_the_failsafe_engages_and_releases() {
    if !vcan_ready() {
        return;
    }
    // One window per fault, 300 cycles apart (recovery takes 20 good cycles).
    let faults = [
        ("sensor", "drop", 300, 309, ""),
        ("sensor", "corrupt", 600, 609, ""),
        ("sensor", "duplicate", 900, 909, ""),
        ("command", "corrupt", 1200, 1209, ""),
        ("command", "duplicate", 1500, 1509, ""),
        ("command", "bus_off", 2100, 2199, ""),
        ("sensor", "bus_off", 2400, 2499, ""),
    ];
    let mut extra = String::from("[can]\nlayout = \"classic\"\nstale_after_us = 50000\n");
    for (m, k, a, b, more) in faults {
        extra += &format!("[[can.fault]]\nmessage = \"{m}\"\nkind = \"{k}\"\nfrom_cycle = {a}\nto_cycle = {b}\n{more}");
    }
    // A delay far beyond stale_after_us: staleness is a realtime notion, and
    // lockstep waits for the late command and takes it.
    extra += "[[can.fault]]\nmessage = \"command\"\nkind = \"delay\"\nfrom_cycle = 1800\nto_cycle = 1801\ndelay_us = 120000\n";
    let schedule = variant("ride_grade_b_80kmh.toml", "faults", &extra);
    let out = scratch_kept("faults");
    let s = run_can(&schedule, "2.8", &out);
    let (p, c) = (&s["can"]["plant"], &s["can"]["controller"]);
    eprintln!("plant received {p}\ncontroller received {c}");
    // Detected where they happen.
    assert!(
        c["lost"].as_u64().unwrap() >= 10,
        "dropped sensor frames: {c}"
    );
    assert!(
        c["corrupt"].as_u64().unwrap() >= 10,
        "corrupt sensor frames: {c}"
    );
    assert!(
        c["repeated"].as_u64().unwrap() >= 10 * 5,
        "duplicated sensor frames: {c}"
    );
    assert!(p["corrupt"].as_u64().unwrap() >= 5, "corrupt commands: {p}");
    // Lockstep waits for both copies of a duplicated command: each is seen.
    assert!(
        p["repeated"].as_u64().unwrap() >= 10,
        "duplicated commands: {p}"
    );
    assert_eq!(
        p["stale"], 0,
        "delayed commands are waited for in lockstep: {p}"
    );
    assert_eq!(s["degraded"], true);
    // Each window engages a fail-safe shortly after it starts and releases it before the next.
    let rows = command_rows(&out.join("run.mcap"));
    assert_eq!(rows.len(), 2800);
    for (m, k, a, _, _) in faults {
        let engaged = rows[a as usize..a as usize + 150]
            .iter()
            .any(|r| r.1 != 0 || r.2);
        assert!(engaged, "{m} {k} at {a}: no fail-safe engaged");
        let released = rows[a as usize + 250..a as usize + 300]
            .iter()
            .all(|r| r.1 == 0 && !r.2);
        assert!(released, "{m} {k} at {a}: fail-safe not released");
    }
    assert!(
        rows[..290].iter().all(|r| r.1 == 0 && !r.2),
        "clean before the first fault"
    );
    assert!(
        rows[1790..2090].iter().all(|r| r.1 == 0 && !r.2),
        "the delayed commands engaged no fail-safe"
    );
    // The faults act by cycle: the same run again gives the same figures, and the replay does too.
    let again = run_can(&schedule, "2.8", &scratch_kept("faults_again"));
    for key in ["ride", "failsafe_cycles", "plant_failsafe_cycles", "events"] {
        assert_eq!(again[key], s[key], "{key}");
    }
    assert_eq!(again["can"]["plant"], s["can"]["plant"]);
    replays_bit_for_bit(&out);
}

#[test]
fn vcan_lockstep_waits_for_a_stopped_or_slowed_controller_and_gives_the_same_result() {
    if !vcan_ready() {
        return;
    }
    for layout in ["classic", "fd"] {
        let schedule = variant(
            "ride_grade_b_80kmh.toml",
            &format!("ls_{layout}"),
            &format!("[can]\nlayout = \"{layout}\"\n"),
        );
        let plain = run_can(&schedule, "2", &scratch_kept(&format!("ls_plain_{layout}")));
        // 5 ms more controller work in each of its first 300 periods, and the
        // controller stopped for 2 s once the loop runs.
        let out = scratch_kept(&format!("ls_stopped_{layout}"));
        let mut child = Command::new(env!("CARGO_BIN_EXE_skyloop"))
            .args(["run", schedule.to_str().unwrap(), "--transport", "can", "--can-iface", "vcan0", "--mode", "lockstep", "--duration-s", "2"])
            .args(["--set", r#"inject=[{task="controller",kind="delay",extra_us=5000,from_cycle=0,to_cycle=299}]"#, "--out", out.to_str().unwrap()])
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        let pid = controller_pid_once_running(&out, 20).to_string();
        assert!(Command::new("kill")
            .args(["-STOP", &pid])
            .status()
            .unwrap()
            .success());
        std::thread::sleep(std::time::Duration::from_secs(2));
        assert!(Command::new("kill")
            .args(["-CONT", &pid])
            .status()
            .unwrap()
            .success());
        assert!(child.wait().unwrap().success());
        let s: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        for key in [
            "ride",
            "cycles",
            "failsafe_cycles",
            "plant_failsafe_cycles",
            "degraded",
            "events",
        ] {
            assert_eq!(s[key], plain[key], "{layout}: {key}");
        }
        assert_eq!(s["can"]["plant"], plain["can"]["plant"], "{layout}");
        assert_eq!(s["degraded"], false, "{layout}: {s}");
        let loop_s = s["phases"]["loop_s"].as_f64().unwrap();
        eprintln!(
            "{layout}: lockstep loop {:.2} s undisturbed, {loop_s:.2} s slowed and stopped",
            plain["phases"]["loop_s"].as_f64().unwrap()
        );
        assert!(
            loop_s >= 3.5,
            "{layout}: the delay and the stop were waited for: {loop_s} s"
        );
    }
}

#[test]
fn vcan_a_realtime_run_with_misses_and_a_late_command_replays_bit_for_bit() {
    if !vcan_ready() {
        return;
    }
    for layout in ["classic", "fd"] {
        // Misses made certain: 1.5 ms more controller work on its cycles 100
        // to 149. Then each command for frames 500 to 599 30 ms late: a few, as
        // the controller then skips to the newest frame. The plant judges each
        // as its layout allows (on classic CAN one that ends a silence of 16
        // frames is refused: its 4-bit answer cannot tell its frame), and what
        // it took up must be what the replayed controller sent. A loaded
        // machine may stall the controller past its socket's queue: the
        // frames lost there replay too (see the `lose_sensor` test).
        let schedule = variant(
            "ride_grade_b_80kmh.toml",
            &format!("rt_{layout}"),
            &format!(
                "[can]\nlayout = \"{layout}\"\n[[can.fault]]\nmessage = \"command\"\nkind = \"delay\"\ndelay_us = 30000\nfrom_cycle = 500\nto_cycle = 600\n\
                 [[inject]]\ntask = \"controller\"\nkind = \"delay\"\nextra_us = 1500\nfrom_cycle = 100\nto_cycle = 149\n"
            ),
        );
        let out = scratch_kept(&format!("rt_replay_{layout}"));
        let s = run_can_in(&schedule, "realtime", "1", &out);
        let misses = s["timing"]["deadline_misses"].as_u64().unwrap();
        let p = &s["can"]["plant"];
        eprintln!("{layout}: realtime over CAN with {misses} misses, {} overruns, link errors {}; the plant refused {} stale and {} unmatched", s["timing"]["overruns"], s["can"]["link_errors"], p["stale"], p["unmatched"]);
        let c: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("controller.json")).unwrap())
                .unwrap();
        eprintln!(
            "{layout}: the controller's socket dropped {} sensor messages",
            c["can"]["dropped"]
        );
        assert!(misses >= 1, "{layout}: the injected delay must show");
        replays_bit_for_bit(&out);
    }
}

#[test]
fn vcan_a_realtime_run_whose_controller_lost_sensor_messages_replays_and_a_changed_command_does_not(
) {
    use skyloop_runtime::decisions::{self, ControllerDecision, InputRecord};
    if !vcan_ready() {
        return;
    }
    for (layout, per_frame) in [("classic", 5), ("fd", 1)] {
        // The controller's socket loses 16 frames' worth of sensor messages
        // (planted: what a queue that overflowed drops, made certain). On
        // classic CAN the frame 16 later completes the one the loss cut (one
        // alive counter), a frame no replayed bus can assemble: the replay
        // takes the controller's recorded input there, and follows the count
        // of frames lost for the rest.
        let schedule = variant(
            "ride_grade_b_80kmh.toml",
            &format!("lose_{layout}"),
            &format!("[can]\nlayout = \"{layout}\"\n"),
        );
        let out = scratch_kept(&format!("lose_sensor_{layout}"));
        let o = run_can_command(&schedule, "realtime", "1", &out)
            .env(skyloop_runtime::planted::VAR, "lose_sensor")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let c: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("controller.json")).unwrap())
                .unwrap();
        let dropped = c["can"]["dropped"].as_u64().unwrap();
        assert!(
            dropped >= 16 * per_frame,
            "{layout}: the planted loss is counted as dropped: {}",
            c["can"]
        );
        let replay = skyloop(&["replay", out.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&replay.stdout);
        eprintln!("{layout}: {text}");
        assert!(
            replay.status.success() && text.contains("equals the run bit for bit"),
            "{layout}: {text}{}",
            String::from_utf8_lossy(&replay.stderr)
        );
        // The first activation after the loss: with its command changed the
        // replay must leave the run there.
        let path = out.join(decisions::CONTROLLER_FILE);
        let log = decisions::read::<ControllerDecision>(&path).unwrap();
        let inputs = decisions::read::<InputRecord>(&out.join(decisions::INPUTS_FILE)).unwrap();
        let after = inputs.iter().position(|i| i.dropped > 0).unwrap();
        let mut changed =
            decisions::DecisionLog::<ControllerDecision>::create(&path, log.len() as u64).unwrap();
        for (i, d) in log.iter().enumerate() {
            let mut d = *d;
            if i == after {
                d.command_hash ^= 1;
            }
            changed.push(&d);
        }
        changed.finish().unwrap();
        let replay = skyloop(&["replay", out.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&replay.stdout);
        assert_eq!(replay.status.code(), Some(1), "{layout}: {text}");
        assert!(
            text.contains(&format!(
                "controller task cycle {}: the currents it commanded",
                log[after].task_cycle
            )),
            "{layout}: {text}"
        );
    }
}

#[test]
fn vcan_a_receive_queue_that_overflows_counts_every_frame_the_kernel_dropped() {
    use skyloop_io::can::socket::{CanPort, RCVBUF_BYTES};
    if !vcan_ready() {
        return;
    }
    // Frames sent to a socket nobody reads: what its queue cannot hold the
    // kernel drops, and each frame read after says how many so far. Every
    // frame sent is either read or dropped.
    let (tx, rx) = (
        CanPort::open("vcan0").unwrap(),
        CanPort::open("vcan0").unwrap(),
    );
    eprintln!(
        "receive queue: {} bytes granted for {RCVBUF_BYTES} asked (the kernel reports twice)",
        rx.rcvbuf_bytes()
    );
    let sent = 30_000u64;
    for k in 0..sent {
        let data = k.to_le_bytes();
        let until = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while tx.send(0x7A1, &data, false).is_err() {
            assert!(std::time::Instant::now() < until, "vcan0 took no frame {k}");
            std::thread::yield_now();
        }
    }
    let (mut read, mut last) = (0u64, None);
    while let Some(r) = rx.recv() {
        assert_eq!(r.id, 0x7A1);
        last = Some(u64::from_le_bytes(r.data[..8].try_into().unwrap()));
        read += 1;
    }
    // The kernel stamps its count on each frame it queues: a frame sent now
    // carries every drop so far.
    tx.send(0x7A1, &sent.to_le_bytes(), false).unwrap();
    let until = std::time::Instant::now() + std::time::Duration::from_secs(5);
    let after = loop {
        if let Some(r) = rx.recv() {
            break r;
        }
        assert!(
            std::time::Instant::now() < until,
            "the frame after came not"
        );
        std::thread::yield_now();
    };
    assert_eq!(after.data[..8], sent.to_le_bytes());
    let dropped = rx.dropped();
    eprintln!("{read} frames read, {dropped} dropped");
    assert!(
        dropped > 0,
        "{read} read: the queue held them all; send more"
    );
    assert_eq!(read + dropped, sent);
    assert_eq!(
        last,
        Some(read - 1),
        "those read are the first sent, in order"
    );
}

#[test]
fn vcan_errors_name_the_interface() {
    if !vcan_ready() {
        return;
    }
    let schedule = schedules().join("ride_grade_b_80kmh.toml");
    let try_iface = |iface: &str| {
        let o = skyloop(&[
            "run",
            schedule.to_str().unwrap(),
            "--transport",
            "can",
            "--can-iface",
            iface,
            "--mode",
            "lockstep",
            "--duration-s",
            "0.1",
            "--out",
            scratch_kept("err").to_str().unwrap(),
        ]);
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = try_iface("vcan9");
    assert!(e.contains("CAN interface vcan9: no such interface"), "{e}");
    // An interface that exists but is down.
    let made = Command::new("ip")
        .args(["link", "add", "dev", "vcan7", "type", "vcan"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if made {
        let e = try_iface("vcan7");
        let _ = Command::new("ip").args(["link", "del", "vcan7"]).status();
        assert!(
            e.contains("CAN interface vcan7: the interface is down"),
            "{e}"
        );
    }
}

#[test]
fn vcan_candump_log_decodes_with_cantools_to_the_recorded_values() {
    if !vcan_ready() {
        return;
    }
    let out = scratch_kept("interop");
    let log = out.join("candump.log");
    let mut dump = Command::new("candump")
        .args(["-L", "vcan0,101:7FF,201:7FF,7FF:7FF"])
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(Stdio::null())
        .spawn()
        .expect("candump (can-utils) runs");
    // candump is listening once it logs a probe frame (ID 0x7FF, no skyloop
    // message): under emulation its start-up takes longer than any fixed wait.
    let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !std::fs::read_to_string(&log)
        .unwrap_or_default()
        .contains("7FF#")
    {
        assert!(
            std::time::Instant::now() < until,
            "candump never logged a probe frame"
        );
        let _ = Command::new("cansend").args(["vcan0", "7FF#00"]).status();
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let schedule = variant(
        "ride_grade_b_80kmh.toml",
        "interop",
        "[can]\nlayout = \"classic\"\n",
    );
    let s = run_can(&schedule, "1", &out);
    std::thread::sleep(std::time::Duration::from_millis(300));
    let _ = dump.kill();
    let _ = dump.wait();
    assert_eq!(s["degraded"], false);
    let dbc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../io/dbc/skyloop.dbc");
    // cantools decodes the log; a CRC-8 SAE J1850 written here from the polynomial
    // checks each frame's E2E byte; both are compared with run.mcap.
    let report = python(
        r##"
import json, sys, cantools
sys.path.insert(0, sys.argv[-1])
from mcap_rows import rows
db = cantools.database.load_file(sys.argv[1])
def crc8(data):
    c = 0xFF
    for b in data:
        c ^= b
        for _ in range(8):
            c = ((c << 1) ^ 0x1D) & 0xFF if c & 0x80 else (c << 1) & 0xFF
    return c ^ 0xFF
assert crc8(b"123456789") == 0x4B
sensors, commands = [], []
for line in open(sys.argv[2]):
    frame = line.split()[2]
    ident, data = frame.split("#")
    ident, data = int(ident, 16), bytes.fromhex(data)
    if ident == 0x7FF:
        continue  # the probe that showed candump listening
    assert crc8(ident.to_bytes(2, "little") + data[:7]) == data[7], line
    msg = db.decode_message(ident, data)
    (sensors if ident == 0x101 else commands).append(msg)
state = {}
for _, topic, d in rows(sys.argv[3], ["/plant/sensors", "/controller/command"]):
    state.setdefault(topic, {})[d["cycle"]] = d
worst_accel = max(abs(s["AccelFl"] - state["/plant/sensors"][k]["accel_fl_mps2"]) for k, s in enumerate(sensors))
worst_current = max(max(abs(c["Current" + w] - state["/controller/command"][k + 1]["current_cmd_a"][i]) for i, w in enumerate(["Fl", "Fr", "Rl", "Rr"])) for k, c in enumerate(commands[:-1]))
print(json.dumps({"sensor_frames": len(sensors), "command_frames": len(commands), "worst_accel": worst_accel, "worst_current": worst_current}))
"##,
        &[
            dbc.to_str().unwrap(),
            log.to_str().unwrap(),
            out.join("run.mcap").to_str().unwrap(),
        ],
    );
    let r: Value = serde_json::from_str(report.trim()).unwrap();
    eprintln!("candump + cantools: {r}");
    assert_eq!(r["sensor_frames"], 1000);
    assert_eq!(r["command_frames"], 1000);
    // The accelerometer's DBC resolution is 0.002 m/s^2: half of it after
    // rounding; the recording's 1 mm/s^2 holds the DBC's multiples exactly.
    assert!(r["worst_accel"].as_f64().unwrap() <= 0.001 + 1e-6, "{r}");
    // The plant applies exactly what the frame says (multiples of 1.2 mA), as
    // the recording's 1 uA resolution keeps it.
    assert!(r["worst_current"].as_f64().unwrap() < 1e-6, "{r}");

    // The plant's own record of the bus, `/can/frames` as `skyloop candump`
    // writes it, holds the frames candump saw, and canplayer takes it.
    let ours = out.join("skyloop.log");
    let o = skyloop(&[
        "candump",
        out.to_str().unwrap(),
        "--out",
        ours.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let by_id = |text: &str| {
        let mut m = std::collections::BTreeMap::<String, Vec<String>>::new();
        for line in text.lines() {
            let f: Vec<&str> = line.split_whitespace().collect();
            assert_eq!(f.len(), 3, "{line}");
            assert_eq!(f[1], "vcan0", "{line}");
            let (id, data) = f[2].split_once('#').unwrap();
            if id == "101" || id == "201" {
                m.entry(id.to_string()).or_default().push(data.to_string());
            }
        }
        m
    };
    let ours_text = std::fs::read_to_string(&ours).unwrap();
    let (mine, theirs) = (
        by_id(&ours_text),
        by_id(&std::fs::read_to_string(&log).unwrap()),
    );
    assert_eq!(mine["101"], theirs["101"], "the sensor frames sent");
    // The plant may stop before it reads the answer to its last frame.
    let (a, b) = (&mine["201"], &theirs["201"]);
    assert!(
        b.starts_with(a) && b.len() - a.len() <= 1,
        "{} commands read, {} on the bus",
        a.len(),
        b.len()
    );
    assert_eq!(s["can"]["frames_recorded"], ours_text.lines().count());
    assert_eq!(s["can"]["frames_dropped"], 0);
    let played = Command::new("canplayer")
        .args(["-t", "-g", "0", "-I", ours.to_str().unwrap()])
        .output()
        .expect("canplayer (can-utils) runs");
    assert!(
        played.status.success(),
        "canplayer refused the log: {}",
        String::from_utf8_lossy(&played.stderr)
    );
}

#[test]
fn vcan_a_forged_command_is_never_taken_up_by_a_standalone_plant() {
    use skyloop_io::can::codec::Database;
    use skyloop_io::can::e2e::LinkCounters;
    use skyloop_io::can::protocol::{CommandWire, Layout};
    use skyloop_io::can::socket::CanPort;
    if !vcan_ready() {
        return;
    }
    // A plant on the bus with no controller: every command on the bus is foreign.
    let schedule = variant(
        "ride_grade_b_80kmh.toml",
        "forged",
        "[can]\nlayout = \"fd\"\n[run]\nmode = \"realtime\"\ntransport = \"can\"\ncan_iface = \"vcan0\"\nduration_s = 3.0\n",
    );
    let out = scratch_kept("forged_out");
    let mut plant = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args([
            "plant-node",
            schedule.to_str().unwrap(),
            "--run-id",
            &format!("forged{}", std::process::id()),
            "--out",
            out.to_str().unwrap(),
            "--standalone",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Valid CRC, counters in sequence, currents in range: only the `answers` field,
    // far ahead of any frame the plant can have sent, gives them away.
    let db = Database::parse(Path::new("skyloop.dbc"), skyloop_io::can::SKYLOOP_DBC).unwrap();
    let wire = CommandWire::new(&db, Layout::Fd).unwrap();
    let port = CanPort::open("vcan0").unwrap();
    let mut counters = LinkCounters::default();
    let mut frame = [0u8; 64];
    let mut sent = 0u64;
    // Sent for as long as the plant runs, so that its start-up time (seconds
    // under emulation) cannot decide how many reach it; bounded in case it hangs.
    let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::time::Instant::now() < until && plant.try_wait().unwrap().is_none() {
        let (id, len) = wire
            .encode(
                &[1.5; 4],
                0,
                0xFFFF_0000 + sent,
                sent as u8,
                &mut counters,
                &mut frame,
            )
            .unwrap();
        port.send(id, &frame[..len], true).unwrap();
        sent += 1;
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let o = plant.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plant.json")).unwrap()).unwrap();
    let can = &p["can"];
    eprintln!(
        "{sent} forged commands sent; plant: {can}, fail-safe cycles {} of {}",
        p["plant_failsafe_cycles"], p["cycles"]
    );
    // Those sent before the plant's socket opened never reach it; every one that
    // did and passed E2E was refused as answering no frame it sent.
    let (ok, unmatched) = (
        can["ok"].as_u64().unwrap(),
        can["unmatched"].as_u64().unwrap(),
    );
    assert!(ok >= 300 && unmatched + 2 >= ok, "{sent} sent: {p}");
    assert_eq!(
        p["unmatched_commands"], can["unmatched"],
        "the result counts what the link refused"
    );
    let taken = python(
        "import sys\nfrom mcap.reader import make_reader\nprint(sum(1 for _ in make_reader(open(sys.argv[1], 'rb')).iter_messages(topics=['/plant/take_up'])))",
        &[out.join("run.mcap").to_str().unwrap()],
    );
    assert_eq!(taken.trim(), "0", "forged commands were taken up");
    // With no good command the plant held its fail-safe throughout (after the first timeout).
    let rows = command_rows(&out.join("run.mcap"));
    assert!(
        rows.iter().skip(100).all(|r| r.2),
        "the plant left its fail-safe without a controller"
    );
}

/// The example DCU (`examples/damper-ecu/ecu.py`) on vcan0, stopped with
/// SIGTERM when dropped, its report then read.
struct Dcu {
    child: std::process::Child,
    report: PathBuf,
}

impl Dcu {
    /// Starts it and waits until its socket is open: a frame sent before is lost.
    fn start(report: &Path) -> Dcu {
        use std::io::BufRead;
        let dir = common::repo().join("examples/damper-ecu");
        let mut child = Command::new("python3")
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .arg(dir.join("ecu.py"))
            .args(["--iface", "vcan0", "--dbc"])
            .arg(dir.join("damper_ecu.dbc"))
            .arg("--report")
            .arg(report)
            .args(["--max-s", "600"])
            .stderr(Stdio::piped())
            .spawn()
            .expect("python3 examples/damper-ecu/ecu.py");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(|l| l.ok())
            {
                let _ = tx.send(line.clone());
                eprintln!("dcu: {line}");
            }
        });
        // Python and cantools start slowly under emulation, the more on a loaded machine.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(600);
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match rx.recv_timeout(left) {
                Ok(l) if l.contains("listening") => break,
                Ok(_) => continue,
                Err(_) => {
                    let _ = child.kill();
                    panic!("the example DCU did not open vcan0 within 600 s");
                }
            }
        }
        Dcu {
            child,
            report: report.to_path_buf(),
        }
    }

    /// Stops it and reads its report.
    fn stop(mut self) -> Value {
        self.terminate();
        let text = std::fs::read_to_string(&self.report).expect("the DCU's report");
        serde_json::from_str(&text).unwrap()
    }

    fn terminate(&mut self) {
        // SAFETY: a signal to our own child, which has not been waited for.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let _ = self.child.wait();
    }
}

impl Drop for Dcu {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            self.terminate();
        }
    }
}

/// The example DCU's schedule in a writable folder, its paths absolute, with `extra` appended.
fn dcu_schedule(name: &str, extra: &str) -> PathBuf {
    let dir = common::repo().join("examples/damper-ecu");
    let text = std::fs::read_to_string(dir.join("damper_ecu.toml"))
        .unwrap()
        .replace("\"../../", &format!("\"{}/../../", dir.display()))
        .replace(
            "\"damper_ecu.dbc\"",
            &format!("\"{}/damper_ecu.dbc\"", dir.display()),
        );
    let path = scratch_kept(name).join("schedule.toml");
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
}

#[test]
fn vcan_a_foreign_ecu_closes_the_loop_over_its_own_dbc_in_lockstep_and_real_time() {
    if !vcan_ready() {
        return;
    }
    let dir = scratch_kept("vcan_dcu");
    let schedule = dcu_schedule("vcan_dcu_schedule", "");
    let commands = |s: &Value| s["can"]["messages"]["DamperCmd"].clone();
    // Lockstep, twice: the same ride, decision for decision.
    let mut rides = Vec::new();
    for n in 0..2 {
        let dcu = Dcu::start(&dir.join(format!("dcu{n}.json")));
        let out = dir.join(format!("lockstep{n}"));
        let s = run_can(&schedule, "2", &out);
        let report = dcu.stop();
        let c = commands(&s);
        assert_eq!(c["received"], 200, "one command per 10 ms BodyAcc: {c}");
        for k in ["corrupt", "repeated", "lost", "out_of_range"] {
            assert_eq!(c[k], 0, "{k}: {c}");
        }
        assert_eq!(
            s["can"]["messages"]["DcuStatus"]["received"], 20,
            "{}",
            s["can"]
        );
        assert_eq!(
            s["failsafe_cycles"], 0,
            "the DCU had ignition and speed throughout: {s}"
        );
        assert_eq!(s["plant_failsafe_cycles"], 0, "{s}");
        // The DCU checked every CRC and counter of what the bench sent.
        assert_eq!(report["e2e_errors_total"], 0, "{report}");
        assert_eq!(report["frames"]["BodyAcc"], 200, "{report}");
        assert_eq!(report["frames"]["VehicleSpeed"], 100, "{report}");
        assert_eq!(report["frames"]["Ignition"], 20, "{report}");
        assert_eq!(report["commands_sent"], 200, "{report}");
        rides.push((
            s["ride"].clone(),
            std::fs::read(out.join("plant.decisions")).unwrap(),
        ));
    }
    assert_eq!(
        rides[0].0, rides[1].0,
        "lockstep repeated gives the same ride"
    );
    assert!(
        rides[0].1 == rides[1].1,
        "and the same decisions, bit for bit"
    );

    // Vehicle speed stops for a second: the DCU goes to its own fail-safe
    // (1 A on every corner, its code 1) within 50 ms and leaves it after.
    let faulted = dcu_schedule(
        "vcan_dcu_fault",
        "[[can.fault]]\nkind = \"drop\"\nmessage = \"VehicleSpeed\"\nfrom_cycle = 500\nto_cycle = 1499\n",
    );
    let dcu = Dcu::start(&dir.join("dcu_fault.json"));
    let s = run_can(&faulted, "2.5", &dir.join("fault"));
    let report = dcu.stop();
    assert_eq!(report["speed_timeouts"], 1, "{report}");
    let fs = s["failsafe_cycles"].as_u64().unwrap();
    // Speed last came at 480 ms; 4 BodyAcc ticks later the DCU gives up, and
    // it is back with the first speed frame at 1500 ms.
    assert!((900..=1030).contains(&fs), "{fs} fail-safe cycles: {s}");
    assert_eq!(
        s["can"]["messages"]["VehicleSpeed"]["sent"], 75,
        "{}",
        s["can"]
    );

    // The residual bus switches the ignition off for half a second: the DCU
    // holds its fail-safe from the first Ignition frame that says so to the
    // first that says on again.
    let ignition = dcu_schedule(
        "vcan_dcu_ignition",
        "[[can.set]]\nsignal = \"Ignition.IgnitionOn\"\nvalue = 0\nfrom_cycle = 1000\nto_cycle = 1499\n",
    );
    let dcu = Dcu::start(&dir.join("dcu_ignition.json"));
    let s = run_can(&ignition, "2", &dir.join("ignition"));
    let report = dcu.stop();
    let fs = s["failsafe_cycles"].as_u64().unwrap();
    assert!((490..=515).contains(&fs), "{fs} fail-safe cycles: {s}");
    assert_eq!(report["speed_timeouts"], 0, "{report}");

    // Real time: the ECU keeps up with its 10 ms command over the bus.
    let dcu = Dcu::start(&dir.join("dcu_rt.json"));
    let s = run_can_in(&schedule, "realtime", "3", &dir.join("realtime"));
    let report = dcu.stop();
    let c = commands(&s);
    assert!(c["received"].as_u64().unwrap() >= 200, "{c}");
    assert_eq!(c["corrupt"], 0, "{c}");
    assert_eq!(report["e2e_errors_total"], 0, "{report}");
    // The plant replays: the ECU's commands as it took them, applied again.
    replays_bit_for_bit(&dir.join("realtime"));
}

/// Deadline misses in each window of `window` cycles from `from`, read from
/// the plant's decisions.
fn misses_by_window(out: &Path, from: u64, window: u64) -> Vec<u64> {
    use skyloop_runtime::decisions::{read, PlantDecision};
    let log = read::<PlantDecision>(&out.join("plant.decisions")).unwrap();
    let mut w = vec![0u64; (log.len() as u64).saturating_sub(from).div_ceil(window) as usize];
    for (k, d) in log.iter().enumerate().skip(from as usize) {
        if d.has(PlantDecision::DEADLINE_MISS) {
            w[((k as u64 - from) / window) as usize] += 1;
        }
    }
    w
}

#[test]
fn vcan_a_3_ms_controller_over_classic_can_keeps_its_frames_past_the_16_bit_wrap() {
    if !vcan_ready() {
        return;
    }
    // Classic CAN carries the cycle's low 16 bits; 65536 is no multiple of 3.
    // Before the fix, every due frame after 65.536 s was missed.
    let base = std::fs::read_to_string(schedules().join("ride_grade_b_80kmh.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", schedules().display()))
        .replace("duration_s = 40.0", "duration_s = 76.0");
    let path = scratch_kept("wrap_schedule").join("schedule.toml");
    std::fs::write(
        &path,
        // A constant law: its light work leaves the misses to the pacing and the link.
        format!("{}\n[[realtime.task]]\nname = \"controller\"\nperiod_us = 3000\n[record]\nmode = \"off\"\n", base.replace("law = \"nnpid\"", "law = \"constant\"\ncurrents_a = [1.0, 1.0, 1.0, 1.0]")),
    )
    .unwrap();
    let out = scratch_kept("wrap");
    let s = run_can_in(&path, "realtime", "75.5", &out);
    let due_per_window = 5000 / 3;
    // 5 s windows from 10 s (after the start) to the wrap, and the two after it.
    let before = misses_by_window(&out, 10_000, 5000);
    let before = &before[..11];
    let after = misses_by_window(&out, 65_536, 5000);
    let after = &after[..2];
    eprintln!(
        "misses per 5 s window before the wrap {before:?}, after {after:?}; {}",
        s["timing"]
    );
    let worst_before = *before.iter().max().unwrap();
    let mean_after = after.iter().sum::<u64>() / 2;
    // Before the fix after the wrap nearly every due frame was missed: more
    // than any window before it, by far, however loaded the machine is.
    assert!(
        mean_after <= worst_before + due_per_window / 10,
        "after the wrap {after:?} misses of {due_per_window} due frames, before it at most {worst_before}"
    );
}

//! The XCP slave against a third-party master: pyxcp 0.29 (`xcp_client.py`)
//! connects to `skyloop run --xcp`, reads the A2L through GET_ID and takes
//! every address from it, SHORT_UPLOADs measurements, DOWNLOADs a new
//! sky-hook gain mid-run, is refused an out-of-range one and an unknown
//! command, runs a DAQ list on the 1 ms event, disconnects and reconnects.
//! What it saw is checked against the run's MCAP (Python mcap reader), the
//! calibration against the summary, the MCAP's `/calibration` and replay:
//! the run replays bit for bit with the change, and without it differs first
//! at, never before, the frame the change took effect at. The A2L passes
//! `a2ltool --check`.

mod common;

use common::skyloop_command;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;

use serde_json::Value;

/// Runs share two cores: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn tests_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests")
}

fn schedule() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/ride_grade_b_80kmh.toml")
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A UDP port nobody uses now.
fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn json(path: &Path) -> Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

fn python(args: &[&str]) -> Output {
    Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(tests_dir().join("xcp_client.py"))
        .args(args)
        .output()
        .expect("python3 runs")
}

/// A run with `args` and a slave on a free port, the master talking to it
/// with a DAQ list of `daq_s`; the check's figures.
fn run_with_master(name: &str, args: &[&str], daq_s: &str) -> (PathBuf, Value) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = common::scratch(name);
    let port = free_port().to_string();
    let listen = format!("127.0.0.1:{port}");
    let mut run = skyloop_command(
        &[
            &[
                "run",
                schedule().to_str().unwrap(),
                "--xcp",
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
    let seen = out.with_extension("master.json");
    let talk = python(&["talk", "127.0.0.1", &port, seen.to_str().unwrap(), daq_s]);
    let status = run.wait().unwrap();
    ok(&talk);
    assert!(status.success(), "skyloop run --xcp failed: {status}");
    let check = python(&["check", seen.to_str().unwrap(), out.to_str().unwrap()]);
    let figures: Value = serde_json::from_str(ok(&check).trim()).unwrap();
    eprintln!("{name}: {figures}");
    (out, figures)
}

/// Calibration: the master's change is the summary's, the MCAP's and the
/// controller's; replay reproduces the run with it, and without it first
/// differs at the change's frame or after. The first difference's frame.
fn check_calibration(out: &Path, figures: &Value) -> u64 {
    let gain = &figures["gain"];
    assert_eq!(
        gain["read_back"], gain["new"],
        "the slave reads back the gain it took"
    );
    assert!(
        figures["out_of_range"]
            .as_str()
            .unwrap()
            .contains("ERR_OUT_OF_RANGE"),
        "{figures}"
    );
    assert_eq!(
        figures["gain_after_refusal"], gain["new"],
        "a refused value changes nothing"
    );
    assert!(
        figures["unknown"]
            .as_str()
            .unwrap()
            .contains("ERR_CMD_UNKNOWN"),
        "{figures}"
    );
    let summary = json(&out.join("summary.json"));
    let applied = summary["calibrations"]
        .as_array()
        .expect("summary.calibrations");
    assert_eq!(applied.len(), 1, "{applied:?}");
    let a = &applied[0];
    assert_eq!(
        (a["parameter"].as_str().unwrap(), &a["old"], &a["new"]),
        ("skyhook.c_sky_ns_per_m", &gain["old"], &gain["new"])
    );
    assert_eq!(summary["xcp"]["changes"].as_array().unwrap().len(), 1);
    let recorded = figures["calibration"].as_array().unwrap();
    assert_eq!(recorded.len(), 1, "one /calibration message: {recorded:?}");
    assert_eq!(
        (
            &recorded[0]["cycle"],
            &recorded[0]["task_cycle"],
            &recorded[0]["new"]
        ),
        (&a["frame_cycle"], &a["task_cycle"], &a["new"])
    );
    assert!(summary["events"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e["what"]
            .as_str()
            .unwrap()
            .starts_with("calibration 1: skyhook.c_sky_ns_per_m")));
    let same = skyloop_command(&["replay", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(ok(&same).contains("equals the run bit for bit"));
    // The same run without the change: the controller's commands part from the run's at its frame, not before.
    let untuned = out.with_extension("untuned");
    let _ = std::fs::remove_dir_all(&untuned);
    std::fs::create_dir_all(&untuned).unwrap();
    for f in std::fs::read_dir(out)
        .unwrap()
        .flatten()
        .filter(|f| f.path().is_file())
    {
        std::fs::copy(f.path(), untuned.join(f.file_name())).unwrap();
    }
    let mut c = json(&untuned.join("controller.json"));
    c.as_object_mut().unwrap().remove("calibrations");
    std::fs::write(untuned.join("controller.json"), c.to_string()).unwrap();
    let differs = skyloop_command(&["replay", untuned.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&differs.stdout);
    assert_eq!(differs.status.code(), Some(1), "{text}");
    let line = text
        .lines()
        .find(|l| l.contains("the currents it commanded for frame"))
        .unwrap_or_else(|| panic!("{text}"));
    let frame: u64 = line.rsplit(' ').next().unwrap().parse().unwrap();
    let at = a["frame_cycle"].as_u64().unwrap();
    // While the controller's fail-safe holds (a stalled machine in real time), its passive current ignores the gain.
    let held = summary["failsafe_cycles"].as_u64().unwrap();
    assert!(frame >= at && frame < at + 1000 + held, "without the change the currents first differ at frame {frame}; it took effect at {at}; the fail-safe held {held} cycles");
    eprintln!("calibration took effect at frame {at} (task cycle {}); untuned commands first differ at frame {frame}", a["task_cycle"]);
    frame
}

#[test]
fn a_master_measures_tunes_and_samples_a_realtime_run() {
    let (out, f) = run_with_master(
        "realtime",
        &["--mode", "realtime", "--duration-s", "12"],
        "2",
    );
    check_calibration(&out, &f);
    assert_eq!(
        f["uploads"], 6,
        "five uploads and one after reconnecting, each equal to the MCAP"
    );
    // Every plant cycle of the DAQ window came, at the plant's own pace.
    let samples = f["daq_samples"].as_u64().unwrap();
    let span = f["daq_last_cycle"].as_u64().unwrap() - f["daq_first_cycle"].as_u64().unwrap() + 1;
    assert!(
        samples as f64 >= 0.99 * span as f64,
        "{samples} DAQ samples over {span} plant cycles"
    );
    assert!(samples > 500, "{samples} DAQ samples in 2 s");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_master_measures_tunes_and_samples_a_lockstep_run() {
    // Paced at twice real time, so that the master's session fits in the run.
    let (out, f) = run_with_master(
        "lockstep",
        &[
            "--mode",
            "lockstep",
            "--duration-s",
            "16",
            "--set",
            "run.lockstep_speed_max=2",
        ],
        "1",
    );
    check_calibration(&out, &f);
    assert!(f["daq_samples"].as_u64().unwrap() > 1000, "{f}");
    let _ = std::fs::remove_dir_all(&out);
}

/// a2ltool (PyPI `a2ltool`): on the PATH, or beside the python3 that installed it.
fn a2ltool() -> PathBuf {
    if Command::new("a2ltool")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        return "a2ltool".into();
    }
    let prefix = Command::new("python3")
        .args(["-c", "import sys; print(sys.prefix)"])
        .output()
        .expect("python3 runs");
    Path::new(String::from_utf8_lossy(&prefix.stdout).trim()).join("bin/a2ltool")
}

/// `skyloop a2l SCHEDULE` (with `extra` arguments) into `a2l`, checked by
/// a2ltool `--strict`; its text.
fn a2l_checked(schedule: &Path, a2l: &Path, extra: &[&str]) -> String {
    ok(&skyloop_command(&[
        "a2l",
        schedule.to_str().unwrap(),
        "--out",
        a2l.to_str().unwrap(),
        "--listen",
        "127.0.0.1:5555",
    ])
    .args(extra)
    .output()
    .unwrap());
    let check = Command::new(a2ltool())
        .arg(a2l)
        .arg("--strict")
        .arg("--check")
        .output()
        .expect("a2ltool runs (pip install a2ltool)");
    let said = ok(&check) + &String::from_utf8_lossy(&check.stderr);
    assert!(said.contains("No problems found"), "{said}");
    std::fs::read_to_string(a2l).unwrap()
}

#[test]
fn the_a2l_passes_a2ltool_and_marks_what_the_law_cannot_take() {
    let dir = common::scratch("a2l");
    for (law, writable) in [("nnpid", 13), ("constant", 1)] {
        let a2l = dir.join(format!("{law}.a2l"));
        let extra: &[&str] = if law == "constant" {
            &[
                "--set",
                "controller.law=constant",
                "--set",
                "controller.currents_a=[0.5, 0.5, 0.5, 0.5]",
            ]
        } else {
            &[]
        };
        let text = a2l_checked(&schedule(), &a2l, extra);
        assert_eq!(text.matches("/begin MEASUREMENT").count(), 70);
        let characteristics = text.matches("/begin CHARACTERISTIC").count();
        assert_eq!(
            characteristics - text.matches("READ_ONLY").count(),
            writable,
            "{law}"
        );
        assert!(
            text.contains("XCP_ON_UDP_IP")
                && text.contains("\"plant_cycle\"")
                && text.contains("\"controller_period\"")
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_paced_lockstep_run_takes_its_time_and_rides_the_same() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::scratch("paced");
    let ride = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let started = std::time::Instant::now();
        ok(&skyloop_command(
            &[
                &[
                    "run",
                    schedule().to_str().unwrap(),
                    "--mode",
                    "lockstep",
                    "--duration-s",
                    "1",
                    "--record",
                    "off",
                    "--out",
                    out.to_str().unwrap(),
                ],
                extra,
            ]
            .concat(),
        )
        .output()
        .unwrap());
        (
            json(&out.join("summary.json"))["ride"].clone(),
            json(&out.join("summary.json"))["phases"]["loop_s"]
                .as_f64()
                .unwrap(),
            started.elapsed(),
        )
    };
    let (fast, _, _) = ride("fast", &[]);
    let (paced, loop_s, _) = ride("paced", &["--set", "run.lockstep_speed_max=1"]);
    assert_eq!(
        fast, paced,
        "pacing delays cycles, it changes nothing they compute"
    );
    // 1000 cycles at 1 ms of the wall each at least: the last starts 0.999 s after the first.
    assert!(
        loop_s >= 0.999,
        "a lockstep run paced at real time took {loop_s} s for 1 s"
    );
    let bad = skyloop_command(&[
        "run",
        schedule().to_str().unwrap(),
        "--mode",
        "lockstep",
        "--set",
        "run.lockstep_speed_max=0",
        "--out",
        dir.join("bad").to_str().unwrap(),
    ])
    .output()
    .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("run.lockstep_speed_max"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_slave_address_or_a_slave_without_recording_is_refused_before_the_run() {
    let dir = common::scratch("refused");
    for (args, says) in [
        (
            vec!["--xcp", "localhost"],
            "key `xcp.listen`: `localhost`: write HOST:PORT",
        ),
        (
            vec!["--xcp", "127.0.0.1:5555", "--record", "off"],
            "key `xcp.listen`: the XCP slave is fed from the recorder's queue",
        ),
        (
            vec!["--xcp", "127.0.0.1:5555", "--record", "preview"],
            "record.every_cycles is 10",
        ),
    ] {
        let o = skyloop_command(
            &[
                &[
                    "run",
                    schedule().to_str().unwrap(),
                    "--mode",
                    "lockstep",
                    "--out",
                    dir.join("r").to_str().unwrap(),
                ],
                &args[..],
            ]
            .concat(),
        )
        .output()
        .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    // A port another process holds: the run stops before its loop, naming the address.
    let held = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let at = held.local_addr().unwrap().to_string();
    let o = skyloop_command(&[
        "run",
        schedule().to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration-s",
        "1",
        "--xcp",
        &at,
        "--out",
        dir.join("held").to_str().unwrap(),
    ])
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("XCP on {at}")), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_ecus_residual_signals_are_writable_characteristics_within_their_dbc_limits() {
    let dir = common::scratch("a2l-residual");
    let a2l = dir.join("dcu.a2l");
    let schedule = common::repo().join("examples/damper-ecu/damper_ecu.toml");
    let text = a2l_checked(&schedule, &a2l, &[]);
    // The DBC's IgnitionOn is 1 bit, [0|1]; the ECU's law has no tunable, so
    // the residual signals are the only writable characteristics.
    let ignition = text
        .split("/begin CHARACTERISTIC ")
        .find(|c| c.starts_with("Ignition.IgnitionOn "))
        .expect("Ignition.IgnitionOn is a CHARACTERISTIC");
    let ignition = &ignition[..ignition.find("/end CHARACTERISTIC").unwrap()];
    assert!(
        ignition.contains("RL_float64 0 CM_number 0 1"),
        "{ignition}"
    );
    assert!(!ignition.contains("READ_ONLY"), "{ignition}");
    let writable: Vec<&str> = text
        .split("/begin CHARACTERISTIC ")
        .skip(1)
        .filter(|c| !c[..c.find("/end CHARACTERISTIC").unwrap()].contains("READ_ONLY"))
        .map(|c| c.split_whitespace().next().unwrap())
        .collect();
    assert!(
        writable.iter().all(|n| n.contains('.')
            && !n.starts_with("nnpid.")
            && !n.starts_with("skyhook.")
            && !n.starts_with("failsafe.")),
        "{writable:?}"
    );
    assert!(writable.contains(&"Ignition.IgnitionOn"), "{writable:?}");
    // Mapped signals and the protection's are not residual: the plant and the E2E write them.
    for mapped in [
        "VehicleSpeed.VehSpeed",
        "VehicleSpeed.VehSpeed_Crc",
        "BodyAcc.AccZ_FL",
    ] {
        assert!(!writable.contains(&mapped), "{mapped}: {writable:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

//! A run that outside events cannot wedge, corrupt or leave behind: a killed
//! supervisor takes its nodes with it, two runs cannot share a folder, a killed
//! plant still leaves a summary and a recording that `skyloop mcap-recover`
//! makes whole (read back by the Python `mcap` package's indexed reader), a
//! signal gives a documented exit status, a state that goes non-finite
//! stops the run at once, and a disk that fills stops it with the OS's reason
//! and still leaves every result.

mod common;

use common::scratch;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde_json::Value;

/// Real-time runs share two cores: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn schedule(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../schedules")
        .join(name)
}

fn start(mode: &str, duration_s: &str, out: &Path) -> (Child, Value) {
    let child = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args([
            "run",
            schedule("snaking_50kmh.toml").to_str().unwrap(),
            "--mode",
            mode,
            "--duration-s",
            duration_s,
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pids = out.join("pids.json");
    let until = Instant::now() + Duration::from_secs(30);
    while !pids.exists() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10));
    }
    (
        child,
        serde_json::from_str(&std::fs::read_to_string(&pids).unwrap()).unwrap(),
    )
}

/// A process that still runs (a zombie waiting for its reaper does not).
fn alive(pid: u64) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s.split(") ").nth(1).unwrap_or("").starts_with('Z'))
        .unwrap_or(false)
}

fn kill(signal: &str, pid: u64) {
    assert!(Command::new("kill")
        .args([signal, &pid.to_string()])
        .status()
        .unwrap()
        .success());
}

fn finish(child: Child) -> Output {
    child.wait_with_output().unwrap()
}

#[test]
fn nodes_do_not_outlive_a_killed_supervisor() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    for mode in ["realtime", "lockstep"] {
        let out = scratch(&format!("orphans_{mode}"));
        // Lockstep runs 25 s of schedule in well under a second: slow it with a long schedule.
        let (child, pids) = start(mode, if mode == "lockstep" { "25" } else { "10" }, &out);
        std::thread::sleep(Duration::from_millis(if mode == "lockstep" {
            150
        } else {
            1200
        }));
        let nodes = [
            pids["plant"].as_u64().unwrap(),
            pids["controller"].as_u64().unwrap(),
        ];
        kill("-9", child.id() as u64);
        let _ = finish(child);
        std::thread::sleep(Duration::from_secs(1));
        for pid in nodes {
            assert!(
                !alive(pid),
                "{mode}: node {pid} still runs 1 s after its supervisor died"
            );
        }
        let plant: Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("plant.json")).expect("the plant wrote its result"),
        )
        .unwrap();
        if plant["cycles"].as_u64().unwrap() < plant["cycles_planned"].as_u64().unwrap() {
            assert_eq!(
                plant["stopped_early"], "the supervisor died: the node stopped on its own",
                "{mode}: {plant}"
            );
        }
    }
}

#[test]
fn a_second_run_on_the_same_folder_is_refused_naming_the_first() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = scratch("shared_out");
    let (first, _) = start("realtime", "3", &out);
    let second = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args([
            "run",
            schedule("ride_grade_b_80kmh.toml").to_str().unwrap(),
            "--mode",
            "lockstep",
            "--duration-s",
            "1",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(second.status.code(), Some(2));
    let e = String::from_utf8_lossy(&second.stderr);
    assert!(e.contains(&format!("in use by run {}", first.id())), "{e}");
    let o = finish(first);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["cycles"], 3000, "the first run's results are whole");
}

#[test]
fn a_killed_plant_leaves_a_summary_and_a_recording_mcap_recover_makes_whole() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = scratch("killed_plant");
    let (child, pids) = start("realtime", "10", &out);
    std::thread::sleep(Duration::from_millis(2500));
    kill("-9", pids["plant"].as_u64().unwrap());
    let o = finish(child);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json"))
            .expect("a summary after the plant's death"),
    )
    .unwrap();
    assert_eq!(s["degraded"], true);
    assert!(
        s["processes"]["plant"]["status"]
            .as_str()
            .unwrap()
            .contains("signal: 9"),
        "{s}"
    );
    assert!(
        s["degraded_reasons"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r.as_str().unwrap().contains("mcap-recover")),
        "{s}"
    );
    let mcap = out.join("run.mcap");
    let rec = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args(["mcap-recover", mcap.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        rec.status.success(),
        "{}",
        String::from_utf8_lossy(&rec.stderr)
    );
    let py = Command::new("python3")
        .arg("-c")
        .arg("import sys\nfrom mcap.reader import SeekingReader\nwith open(sys.argv[1], 'rb') as f:\n  r = SeekingReader(f)\n  print(sum(1 for _ in r.iter_messages(topics=['/timing'])), r.get_summary().statistics.message_count)\n")
        .arg(out.join("run.recovered.mcap"))
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "the indexed reader: {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let counts: Vec<u64> = String::from_utf8_lossy(&py.stdout)
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    // Chunks close every 250 records: about the first 1.5 s to 2.5 s of cycles survive.
    assert!(counts[0] >= 900 && counts[0] <= 2600, "{counts:?}");
    assert!(
        counts[1] >= 4 * counts[0],
        "every topic recovered: {counts:?}"
    );
}

#[test]
fn an_interrupted_run_exits_3_with_its_summary() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = scratch("interrupted");
    let (child, _) = start("realtime", "10", &out);
    std::thread::sleep(Duration::from_millis(1500));
    kill("-TERM", child.id() as u64);
    let o = finish(child);
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        (s["interrupted"].as_bool(), s["degraded"].as_bool()),
        (Some(true), Some(true))
    );
}

#[test]
fn a_state_that_goes_non_finite_stops_the_run_naming_cycle_and_field() {
    // Past the file checks (which now refuse such a car) the loop still guards itself.
    let path = schedule("ride_grade_b_80kmh.toml");
    let mut s = skyloop_schedule::Schedule::load(&path).unwrap();
    s.vehicle.sprung_mass_kg = 1e-300;
    let trace =
        skyloop_runtime::closed_loop::simulate(&s, skyloop_schedule::ControllerKind::Passive, None)
            .unwrap();
    let (cycle, field, value) = trace
        .non_finite
        .expect("the run stopped on a non-finite state");
    assert!(!value.is_finite());
    assert_eq!(
        trace.time_s.len() as u64,
        cycle + 1,
        "it stopped at once, at cycle {cycle} ({field})"
    );
    // And in a file the same number is refused at load.
    let dir = scratch("tiny_mass");
    let car = std::fs::read_to_string(
        path.parent()
            .unwrap()
            .join("../plant/params/light_bus.toml"),
    )
    .unwrap()
    .replace("sprung_mass_kg = 2800.0", "sprung_mass_kg = 1e-300");
    std::fs::write(dir.join("car.toml"), car).unwrap();
    let e = skyloop_runtime_load_error(&dir.join("car.toml"));
    assert!(
        e.contains("car.toml:")
            && e.contains("key `body.sprung_mass_kg`: must lie in [100, 50000], got 1e-300"),
        "{e}"
    );
}

fn skyloop_runtime_load_error(car: &Path) -> String {
    skyloop_plant::vehicle_params::VehicleParams::load(car)
        .unwrap_err()
        .to_string()
}

/// A 512 KiB tmpfs mounted for one test, unmounted when dropped.
struct SmallDisk(PathBuf);

impl SmallDisk {
    /// None where mounting is not allowed (not root) outside CI; under CI that is a failure.
    fn mount(at: PathBuf) -> Option<Self> {
        let ok = Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                "size=512k",
                "tmpfs",
                at.to_str().unwrap(),
            ])
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !ok && std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!(
                "cannot mount a tmpfs at {} (CI runs as root and must)",
                at.display()
            );
        }
        ok.then_some(SmallDisk(at))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_stops_the_run_with_the_os_reason_and_every_result_written() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let disk = scratch("disk_full");
    let Some(_mounted) = SmallDisk::mount(disk.clone()) else {
        eprintln!("skipped: mounting a tmpfs needs root");
        return;
    };
    for mode in ["lockstep", "realtime"] {
        let out = disk.join(mode);
        let started = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_skyloop"))
            .args([
                "run",
                schedule("ride_grade_b_80kmh.toml").to_str().unwrap(),
                "--mode",
                mode,
                "--duration-s",
                "20",
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        // 250 kB of recording is about half a second of run: the run must stop there, not spin or carry on.
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "{mode}: the run took {:?}",
            started.elapsed()
        );
        assert_eq!(o.status.code(), Some(2), "{mode}: {stderr}");
        assert!(
            stderr.contains("run.mcap: cannot write: No space left on device"),
            "{mode}: {stderr}"
        );
        for file in ["plant.json", "controller.json", "summary.json"] {
            assert!(out.join(file).exists(), "{mode}: {file} missing: {stderr}");
        }
        let s: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["degraded"], true);
        assert!(
            s["recording"]["error"]
                .as_str()
                .unwrap()
                .contains("No space left on device"),
            "{s}"
        );
        let kept = s["recording"]["records_kept"].as_u64().unwrap();
        assert!(kept >= 250, "{mode}: {s}");
        let pids: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("pids.json")).unwrap()).unwrap();
        for node in ["plant", "controller"] {
            assert!(
                !alive(pids[node].as_u64().unwrap()),
                "{mode}: the {node} still runs"
            );
        }
        // What the summary says was kept is there: recovered into the other scratch folder.
        let recovered = scratch(&format!("disk_full_recovered_{mode}")).join("run.mcap");
        let rec = Command::new(env!("CARGO_BIN_EXE_skyloop"))
            .args([
                "mcap-recover",
                out.join("run.mcap").to_str().unwrap(),
                "--out",
                recovered.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(
            rec.status.success(),
            "{}",
            String::from_utf8_lossy(&rec.stderr)
        );
        let py = Command::new("python3")
            .arg("-c")
            .arg("import sys\nfrom mcap.reader import SeekingReader\nwith open(sys.argv[1], 'rb') as f:\n  print(sum(1 for _ in SeekingReader(f).iter_messages(topics=['/timing'])))\n")
            .arg(&recovered)
            .output()
            .unwrap();
        assert!(
            py.status.success(),
            "the indexed reader: {}",
            String::from_utf8_lossy(&py.stderr)
        );
        let timing: u64 = String::from_utf8_lossy(&py.stdout).trim().parse().unwrap();
        assert!(
            timing >= kept,
            "{mode}: {timing} cycles recovered, the summary says {kept} kept"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}

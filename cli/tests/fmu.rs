//! FMUs as skyloop's models. A virtual ECU built by pythonfmu3 (a tool that
//! is not skyloop, from `tests/fmu/Ecu.py`) runs as the controller in
//! lockstep and in real time; its currents, read from the recording by the
//! Python mcap reader, are checked against its law computed again from the
//! recorded sensor frames (`tests/fmu/ecu_check.py`). Wrong FMUs are refused
//! before the run, naming the FMU and the variable; an FMU that fails mid-run
//! stops it, naming the cycle.
//!
//! A pythonfmu FMU runs Python inside the process that loads it, and needs
//! libpython there: skyloop loads the library of the `python3` on the path
//! itself (or one the FMU ships in its resources), before the FMU's code, and
//! says so in the run's notes. Without either the load fails, naming the FMU
//! and what was tried.

mod common;

use common::{schedules, scratch, summary};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};

use serde_json::Value;

/// Real-time runs share two cores: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn tests_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests")
}

fn skyloop(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args(args)
        .output()
        .expect("skyloop runs")
}

/// `skyloop` with a `PATH` on which there is no `python3`.
fn skyloop_without_python(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .env("PATH", scratch("empty_path"))
        .args(args)
        .output()
        .expect("skyloop runs")
}

/// The ECU FMU, built once per test process by pythonfmu3.
fn ecu_fmu() -> &'static Path {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| {
        let dir = scratch("ecu_build");
        let o = Command::new("pythonfmu3")
            .arg("build")
            .arg("-f")
            .arg(tests_dir().join("fmu/Ecu.py"))
            .arg("-d")
            .arg(&dir)
            .output()
            .expect("pythonfmu3 runs (scripts/test installs it)");
        assert!(
            o.status.success(),
            "pythonfmu3 build: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        dir.join("Ecu.fmu")
    })
}

/// The shipped grade B ride with the ECU FMU as its law (and `extra` after it).
fn ecu_schedule(name: &str, fmu_table: &str, extra: &str) -> PathBuf {
    let dir = schedules();
    let text = std::fs::read_to_string(dir.join("ride_grade_b_80kmh.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", dir.display()));
    let text = text.replacen("law = \"nnpid\"", "law = \"fmu\"", 1);
    let path = scratch(&format!("schedule_{name}")).join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "{text}\n{extra}\n[controller.fmu]\npath = \"{}\"\n{fmu_table}\n",
            ecu_fmu().display()
        ),
    )
    .unwrap();
    path
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// What ecu_check.py found: the ECU's law checked against the recording.
struct LawCheck {
    /// Commands checked.
    checked: u64,
    /// The worst error (A).
    worst_a: f64,
    /// Commands from the controller's fail-safe.
    failsafe: u64,
    /// Commands of the law on frames with an invalid channel.
    invalid: u64,
    /// Commands of the fail-safe on frames with an invalid channel.
    invalid_failsafe: u64,
    /// Commands that held an older frame's valid value: the controller skipped the newest.
    older: u64,
}

fn check_law(mcap: &Path, gain: f64) -> LawCheck {
    let o = Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(tests_dir().join("fmu/ecu_check.py"))
        .arg(mcap)
        .arg(gain.to_string())
        .arg("0.3")
        .arg(tests_dir())
        .output()
        .expect("python3 runs");
    assert!(
        o.status.success(),
        "ecu_check.py: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let n = |k: &str| {
        v[k].as_u64()
            .unwrap_or_else(|| panic!("ecu_check.py: no {k}: {v}"))
    };
    LawCheck {
        checked: n("checked"),
        worst_a: v["worst_a"].as_f64().unwrap(),
        failsafe: n("failsafe"),
        invalid: n("invalid"),
        invalid_failsafe: n("invalid_failsafe"),
        older: n("older"),
    }
}

const ECU_TABLE: &str = "inputs = { roll_rate_radps = \"p_radps\" }\nstart = { gain = 0.4 }";

/// A dropout of the rear-right accelerometer: the ECU gets its last valid
/// value and `valid = false` for 0.2 s.
const DROPOUT: &str = "[[sensors.fault]]\nchannel = \"accel_rr_mps2\"\nmode = \"dropout\"\nstart_s = 0.5\nend_s = 0.7";

#[test]
fn a_virtual_ecu_fmu_built_by_pythonfmu3_is_the_controller_in_lockstep_and_in_real_time() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = ecu_schedule("ecu", ECU_TABLE, DROPOUT);
    let s = schedule.to_str().unwrap();
    for mode in ["lockstep", "realtime"] {
        let out = scratch(&format!("ecu_{mode}"));
        ok(&skyloop(&[
            "run",
            s,
            "--mode",
            mode,
            "--duration-s",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]));
        let sum = summary(&out);
        assert_eq!(sum["controller"], "fmu");
        // The controller loaded the libpython of python3 for the FMU, and says which.
        let notes = sum["notes"].to_string();
        assert!(
            notes.contains("controller: FMU ")
                && notes.contains("loaded Python's library /")
                && notes.contains("libpython3"),
            "{notes}"
        );
        let LawCheck {
            checked,
            worst_a,
            failsafe,
            invalid,
            invalid_failsafe,
            older,
        } = check_law(&out.join("run.mcap"), 0.4);
        eprintln!("{mode}: {checked} commands checked against the ECU's law, worst {worst_a:.2e} A; {failsafe} from the fail-safe, {invalid} on frames with the dropout, {older} holding an older frame's value");
        // Lockstep hands the controller every frame: it always holds the newest.
        if mode == "lockstep" {
            assert_eq!(older, 0, "lockstep: a command held an older frame's value");
        }
        // Lockstep answers every frame; real time nearly every one, whatever the machine.
        assert!(
            checked >= if mode == "lockstep" { 2000 } else { 1000 },
            "{mode}: {checked} commands"
        );
        // The recording keeps currents to 1 uA and accelerations to 1 mm/s^2.
        assert!(
            worst_a < 1e-4,
            "{mode}: a command differs from the ECU's law by {worst_a} A"
        );
        // Lockstep answers every frame of the dropout with the law. In real
        // time a stalled machine may have the fail-safe hold through it; then
        // its passive current, checked above, is what answers.
        if mode == "lockstep" {
            assert_eq!(
                invalid, 200,
                "lockstep: {invalid} commands answered the dropout's 200 frames with the law"
            );
        } else {
            assert!(
                invalid + invalid_failsafe > 0,
                "{mode}: no command answered a frame of the dropout"
            );
        }
        // The FMU's step is the controller's execution time, as for a built-in law.
        let exec = &sum["timing"]["exec_us"]["controller"];
        assert!(
            exec["count"].as_u64().unwrap() > 0 && exec["p50"].as_f64().unwrap() > 0.0,
            "{exec}"
        );
        if mode == "lockstep" {
            // The same law in one process: the same ride, bit for bit.
            let sim = scratch("ecu_simulate");
            let short = scratch("schedule_ecu_2s").join("ecu.toml");
            std::fs::write(
                &short,
                format!(
                    "{}\n[run]\nduration_s = 2.0\n",
                    std::fs::read_to_string(&schedule).unwrap()
                ),
            )
            .unwrap();
            ok(&skyloop(&[
                "simulate",
                short.to_str().unwrap(),
                "--out",
                sim.to_str().unwrap(),
            ]));
            assert_eq!(sum["ride"], summary(&sim)["ride"]);
        }
        // The run replays bit for bit: the FMU is run again on the recorded decisions.
        let o = skyloop(&["replay", out.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success() && text.contains("equals the run bit for bit"),
            "{text}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn a_wrong_fmu_is_refused_before_the_run_naming_the_fmu_and_the_variable() {
    let junk = scratch("junk").join("junk.fmu");
    std::fs::write(&junk, b"not a zip").unwrap();
    let fmu = ecu_fmu().display().to_string();
    for (name, table, want) in [
        ("missing", "inputs = { roll_rate_radps = \"nope\" }".to_string(), format!("FMU {fmu}: has no variable `nope` (the sensor channel roll_rate_radps)")),
        ("causality", "outputs = { current_fl_a = \"accel_fl_mps2\" }".to_string(), "variable `accel_fl_mps2` (the damper current current_fl_a) has causality input, not output".to_string()),
        ("type", "inputs = { speed_mps = \"valid\" }".to_string(), "variable `valid` (the sensor channel speed_mps) is Boolean, not Float64".to_string()),
        ("unknown", "inputs = { speed_kmh = \"x\" }".to_string(), "[controller.fmu] inputs.speed_kmh: skyloop has no input named `speed_kmh`".to_string()),
        ("start", "start = { nope = 1.0 }".to_string(), "has no variable `nope` (a start value)".to_string()),
        ("key", "inptus = {}".to_string(), "unknown field `inptus`".to_string()),
    ] {
        let schedule = ecu_schedule(&format!("bad_{name}"), &table, "");
        for args in [vec!["simulate", schedule.to_str().unwrap()], vec!["run", schedule.to_str().unwrap(), "--mode", "lockstep"]] {
            let out = scratch(&format!("bad_{name}_{}", args[0]));
            let o = skyloop(&[args.as_slice(), &["--out", out.to_str().unwrap()]].concat());
            let e = String::from_utf8_lossy(&o.stderr);
            assert!(o.status.code() == Some(2) && e.contains(&want) && e.contains("controller.fmu"), "{name} ({}): {e}", args[0]);
            assert!(!out.join("run.mcap").exists(), "{name}: a run started");
        }
    }
    let schedule = ecu_schedule("junk", "", "").to_str().unwrap().to_string();
    let text = std::fs::read_to_string(&schedule)
        .unwrap()
        .replace(&fmu, &junk.display().to_string());
    std::fs::write(&schedule, text).unwrap();
    let o = skyloop(&[
        "simulate",
        &schedule,
        "--out",
        scratch("junk_out").to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(2)
            && e.contains(&format!("FMU {}: not a zip archive", junk.display())),
        "{e}"
    );
    // Its code needs libpython: with no python3 to find it, the load fails, saying so.
    let schedule = ecu_schedule("no_python", ECU_TABLE, "");
    let o = skyloop_without_python(&[
        "simulate",
        schedule.to_str().unwrap(),
        "--out",
        scratch("no_python_out").to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(2)
            && e.contains("Ecu.fmu: its code needs Python's shared library")
            && e.contains("tried: python3: "),
        "{e}"
    );
}

#[test]
fn a_python_fmu_that_ships_libpython_in_its_resources_runs_on_it_without_python3() {
    // The ECU with the interpreter's library copied into its resources, and no python3 on the path.
    let fmu = scratch("ecu_own_python").join("Ecu.fmu");
    std::fs::copy(ecu_fmu(), &fmu).unwrap();
    let add = r#"
import os, sys, sysconfig, zipfile
lib = os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME"))
with zipfile.ZipFile(sys.argv[1], "a", zipfile.ZIP_DEFLATED) as z:
    z.write(lib, "resources/" + os.path.basename(lib))
print(os.path.basename(lib))
"#;
    let o = Command::new("python3")
        .args(["-c", add])
        .arg(&fmu)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lib = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let schedule = ecu_schedule("own_python", ECU_TABLE, "[run]\nduration_s = 1.0");
    let text = std::fs::read_to_string(&schedule)
        .unwrap()
        .replace(&ecu_fmu().display().to_string(), &fmu.display().to_string());
    std::fs::write(&schedule, text).unwrap();
    let o = skyloop_without_python(&[
        "simulate",
        schedule.to_str().unwrap(),
        "--out",
        scratch("own_python_out").to_str().unwrap(),
    ]);
    ok(&o);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(&format!(
            "loaded Python's library resources/{lib} (from the FMU's resources)"
        )),
        "{e}"
    );
}

#[test]
fn an_fmu_that_fails_mid_run_stops_it_naming_the_cycle_and_the_status() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = ecu_schedule("failing", "start = { fail_after_s = 0.5 }", "");
    let s = schedule.to_str().unwrap();
    let sim = scratch("failing_simulate");
    let o = skyloop(&["simulate", s, "--out", sim.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr);
    // pythonfmu answers a failed step with Discard.
    assert!(
        o.status.code() == Some(2)
            && e.contains("cycle 501: FMU")
            && e.contains("fmi3DoStep at t = 0.501 s returned Discard"),
        "{e}"
    );
    // What ran before is kept: the summary says where it stopped.
    let sum = summary(&sim);
    assert!(
        sum["model_error"]
            .as_str()
            .unwrap()
            .contains("returned Discard"),
        "{sum}"
    );
    assert_eq!(sum["cycles"].as_u64(), Some(502));
    let out = scratch("failing_lockstep");
    let o = skyloop(&[
        "run",
        s,
        "--mode",
        "lockstep",
        "--duration-s",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(2)
            && e.contains("the controller's model failed at cycle 501: FMU")
            && e.contains("fmi3DoStep at t = 0.501 s returned Discard"),
        "{e}"
    );
    let sum = summary(&out);
    assert!(sum["cycles"].as_u64().unwrap() >= 500, "{sum}");
    assert!(out.join("run.mcap").exists());
}

/// The skyloop schedule the round trip exports: the grade B ride, cut to `duration_s`.
fn ride(name: &str, law: &str, duration_s: f64) -> PathBuf {
    let dir = schedules();
    let text = std::fs::read_to_string(dir.join("ride_grade_b_80kmh.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", dir.display()));
    let text = text.replacen("law = \"nnpid\"", law, 1);
    let path = scratch(&format!("schedule_{name}")).join(format!("{name}.toml"));
    std::fs::write(&path, format!("{text}\n[run]\nduration_s = {duration_s}\n")).unwrap();
    path
}

#[test]
fn the_car_exported_as_an_fmu_passes_fmpy_matches_simulate_and_imports_back_bit_for_bit() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let currents = ["0.5", "1.0", "1.5", "2.0"];
    let constant = ride(
        "car_constant",
        &format!("law = \"constant\"\ncurrents_a = [{}]", currents.join(", ")),
        2.0,
    );
    let car = scratch("car").join("car.fmu");
    ok(&skyloop(&[
        "export-fmu",
        constant.to_str().unwrap(),
        "--out",
        car.to_str().unwrap(),
    ]));
    // FMPy validates it, reads its units, and simulates it as `skyloop simulate` runs the same car.
    let sim = scratch("car_simulate");
    ok(&skyloop(&[
        "simulate",
        constant.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
    ]));
    let o = Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(tests_dir().join("fmu/car_check.py"))
        .arg(&car)
        .arg(sim.join("trace.csv"))
        .arg("2.0")
        .args(currents)
        .output()
        .expect("python3 runs");
    assert!(
        o.status.success(),
        "car_check.py (FMPy): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    eprintln!("FMPy against skyloop simulate: {v}");
    assert_eq!(v["problems"], serde_json::json!([]), "FMPy's validation");
    assert_eq!(
        v["units"],
        serde_json::json!({"heave_accel_mps2": "m/s2", "roll_rad": "rad", "current_fl_a": "A", "tyre_force_fl_n": "N"})
    );
    assert_eq!(
        (v["rows"].as_u64(), v["compared"].as_u64()),
        (Some(2000), Some(2000))
    );
    for signal in ["heave_accel_mps2", "roll_rad"] {
        let rel = v["relative"][signal].as_f64().unwrap();
        assert!(rel <= 1e-9, "{signal}: FMPy's run of the FMU differs from skyloop simulate by {rel:e} of its largest value");
    }
    // Imported back as the plant: in lockstep, the NN-PID on the exported car
    // rides as on the built-in one.
    let builtin = ride("car_nnpid", "law = \"nnpid\"", 3.0);
    let text = std::fs::read_to_string(&builtin).unwrap();
    let imported = scratch("schedule_car_imported").join("imported.toml");
    std::fs::write(
        &imported,
        text.replacen(
            "[vehicle]\n",
            &format!("[vehicle]\nfmu = \"{}\"\n", car.display()),
            1,
        ),
    )
    .unwrap();
    let (a, b) = (
        scratch("car_builtin_lockstep"),
        scratch("car_imported_lockstep"),
    );
    ok(&skyloop(&[
        "run",
        builtin.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--out",
        a.to_str().unwrap(),
    ]));
    ok(&skyloop(&[
        "run",
        imported.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--out",
        b.to_str().unwrap(),
    ]));
    let (ra, rb) = (&summary(&a)["ride"], &summary(&b)["ride"]);
    assert_eq!(summary(&b)["cycles"], 3000);
    for (name, x) in ra.as_object().unwrap() {
        let (x, y) = (x.as_f64().unwrap(), rb[name].as_f64().unwrap_or(f64::NAN));
        assert!(
            (x - y).abs() <= 1e-9 * x.abs(),
            "ride.{name}: built-in {x}, imported FMU {y}"
        );
    }
}

#[test]
fn a_plant_fmu_with_some_signals_runs_and_the_figures_it_cannot_give_are_absent() {
    let dir = scratch("bounce_build");
    let o = Command::new("pythonfmu3")
        .arg("build")
        .arg("-f")
        .arg(tests_dir().join("fmu/Bounce.py"))
        .arg("-d")
        .arg(&dir)
        .output()
        .expect("pythonfmu3 runs");
    assert!(
        o.status.success(),
        "pythonfmu3 build: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let fmu = dir.join("Bounce.fmu");
    let base = ride(
        "bounce",
        "law = \"constant\"\ncurrents_a = [1.0, 1.0, 1.0, 1.0]",
        4.0,
    );
    let text = std::fs::read_to_string(&base).unwrap();
    let with = |table: &str| {
        let path = scratch("schedule_bounce_fmu").join("bounce.toml");
        std::fs::write(
            &path,
            format!(
                "{text}\n[vehicle.fmu]\npath = \"{}\"\n{table}\n",
                fmu.display()
            ),
        )
        .unwrap();
        path
    };
    let out = scratch("bounce_simulate");
    let schedule = with("start = { amplitude_mps2 = 2.0 }");
    ok(&skyloop(&[
        "simulate",
        schedule.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    let ride = &summary(&out)["ride"];
    // A 2 m/s^2 sine: its RMS is 2 / sqrt(2), over whole periods (4 s of 1.5 Hz).
    let rms = ride["body_accel_rms_mps2"].as_f64().unwrap();
    assert!(
        (rms - 2.0 / 2f64.sqrt()).abs() < 1e-3,
        "body_accel_rms_mps2 {rms}"
    );
    for absent in [
        "roll_angle_peak_rad",
        "pitch_accel_rms_radps2",
        "tire_load_rms_n",
        "suspension_travel_max_m",
    ] {
        assert!(
            ride[absent].is_null(),
            "ride.{absent}: {} from an FMU that has no such signal",
            ride[absent]
        );
    }
    // A renamed signal it lacks, or a current that is no input: refused before the run.
    for (table, want) in [
        ("outputs = { roll_rad = \"phi\" }", "has no variable `phi` (the signal roll_rad)"),
        ("inputs = { current_fl_a = \"heave_accel_mps2\" }", "variable `heave_accel_mps2` (the damper current current_fl_a) has causality output, not input"),
    ] {
        let o = skyloop(&["run", with(table).to_str().unwrap(), "--mode", "lockstep", "--out", scratch("bounce_bad").to_str().unwrap()]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.code() == Some(2) && e.contains("key `vehicle.fmu`") && e.contains(want), "{e}");
    }
}

#[test]
fn an_fmi_2_virtual_ecu_built_by_pythonfmu_is_the_controller_too() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("ecu2_build");
    let o = Command::new("pythonfmu")
        .arg("build")
        .arg("-f")
        .arg(tests_dir().join("fmu/Ecu2.py"))
        .arg("-d")
        .arg(&dir)
        .output()
        .expect("pythonfmu runs (scripts/test installs it)");
    assert!(
        o.status.success(),
        "pythonfmu build: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let schedule = ride("ecu2", "law = \"fmu\"", 2.0);
    let text = std::fs::read_to_string(&schedule).unwrap();
    std::fs::write(
        &schedule,
        format!(
            "{text}\n[controller.fmu]\npath = \"{}\"\n",
            dir.join("Ecu2.fmu").display()
        ),
    )
    .unwrap();
    let out = scratch("ecu2_lockstep");
    ok(&skyloop(&[
        "run",
        schedule.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--out",
        out.to_str().unwrap(),
    ]));
    // Its law, from the recorded frames: the Python mcap reader again.
    let script = r#"
import json, sys
sys.path.insert(0, sys.argv[2])
from mcap_rows import rows
frames, take_ups, worst, n = {}, [], 0.0, 0
for _, topic, r in rows(sys.argv[1], ["/plant/sensors", "/plant/take_up"]):
    if topic == "/plant/sensors":
        frames[r["cycle"]] = r
    else:
        take_ups.append(r)
for r in take_ups:
    c = min(2.0, max(0.0, 1.0 + 50.0 * frames[r["answers_cycle"]]["roll_rate_radps"]))
    worst = max(worst, max(abs(a - b) for a, b in zip(r["current_cmd_a"], [c, 2.0 - c, c, 2.0 - c])))
    n += 1
print(json.dumps({"checked": n, "worst_a": worst}))
"#;
    let o = Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg("-c")
        .arg(script)
        .arg(out.join("run.mcap"))
        .arg(tests_dir())
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["checked"].as_u64(), Some(2000), "{v}");
    assert!(v["worst_a"].as_f64().unwrap() < 1e-5, "{v}");
    let sim = scratch("ecu2_simulate");
    ok(&skyloop(&[
        "simulate",
        schedule.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
    ]));
    assert_eq!(summary(&out)["ride"], summary(&sim)["ride"]);
}

#[test]
fn a_model_exchange_fmu_is_integrated_as_its_exact_solution_says() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // Lag.c built by the system C compiler, zipped with its model description.
    let dir = scratch("lag_build");
    let bin = dir.join("binaries/x86_64-linux");
    std::fs::create_dir_all(&bin).unwrap();
    let o = Command::new("cc")
        .args(["-shared", "-fPIC", "-O2", "-o"])
        .arg(bin.join("Lag.so"))
        .arg(tests_dir().join("fmu/Lag.c"))
        .output()
        .expect("cc runs");
    assert!(
        o.status.success(),
        "cc: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::copy(
        tests_dir().join("fmu/Lag.xml"),
        dir.join("modelDescription.xml"),
    )
    .unwrap();
    let fmu = dir.join("Lag.fmu");
    let zip = "import sys, zipfile\nwith zipfile.ZipFile(sys.argv[1], 'w') as z:\n    z.write(sys.argv[2] + '/modelDescription.xml', 'modelDescription.xml')\n    z.write(sys.argv[2] + '/binaries/x86_64-linux/Lag.so', 'binaries/x86_64-linux/Lag.so')\n";
    let o = Command::new("python3")
        .arg("-c")
        .arg(zip)
        .arg(&fmu)
        .arg(&dir)
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let schedule = ride("lag", "law = \"fmu\"", 1.0);
    let text = std::fs::read_to_string(&schedule).unwrap();
    std::fs::write(
        &schedule,
        format!(
            "{text}\n[controller.fmu]\npath = \"{}\"\nstart = {{ tau_s = 0.02 }}\n",
            fmu.display()
        ),
    )
    .unwrap();
    let out = scratch("lag_lockstep");
    ok(&skyloop(&[
        "run",
        schedule.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--out",
        out.to_str().unwrap(),
    ]));
    // The reference: over each 1 ms step with the frame's speed held, the
    // lag's exact solution; explicit Euler beside it, to show the check can fail.
    let script = r#"
import json, math, sys
sys.path.insert(0, sys.argv[2])
from mcap_rows import rows
frames, take_ups = {}, []
for _, topic, r in rows(sys.argv[1], ["/plant/sensors", "/plant/take_up"]):
    if topic == "/plant/sensors":
        frames[r["cycle"]] = r
    else:
        take_ups.append(r)
gain, tau, h = [0.05, 0.04, 0.03, 0.02], 0.02, 0.001
exact, euler, after = [0.3] * 4, [0.3] * 4, {}
for j in sorted(frames):
    u = frames[j]["speed_mps"]
    exact = [g * u + (x - g * u) * math.exp(-h / tau) for g, x in zip(gain, exact)]
    euler = [x + h * (g * u - x) / tau for g, x in zip(gain, euler)]
    after[j] = (exact, euler)
worst = worst_euler = 0.0
for t in take_ups:
    e, f = after[t["answers_cycle"]]
    worst = max(worst, max(abs(a - b) for a, b in zip(t["current_cmd_a"], e)))
    worst_euler = max(worst_euler, max(abs(a - b) for a, b in zip(f, e)))
print(json.dumps({"checked": len(take_ups), "worst_a": worst, "euler_worst_a": worst_euler}))
"#;
    let o = Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg("-c")
        .arg(script)
        .arg(out.join("run.mcap"))
        .arg(tests_dir())
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    eprintln!("model exchange against the exact solution: {v}");
    assert_eq!(v["checked"].as_u64(), Some(1000), "{v}");
    // The recording keeps currents to 1 uA; RK4's own error here is about 1e-9 A.
    assert!(v["worst_a"].as_f64().unwrap() < 1e-6, "{v}");
    assert!(v["euler_worst_a"].as_f64().unwrap() > 1e-4, "{v}");
}

//! `skyloop run`: two real processes over real iceoryx2 shared memory, in
//! realtime and lockstep, checked against `skyloop simulate`, against injected
//! known delays, and against a controller killed mid-run. The recordings are
//! read back with the Python `mcap` package, a reader that knows nothing of skyloop.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde_json::Value;

/// Real-time runs share two cores: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn skyloop(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skyloop")).args(args).output().expect("skyloop runs")
}

fn schedules() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../schedules")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skyloop-run-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A variant of a shipped schedule in a scratch folder, its parameter paths
/// made absolute so they resolve from there.
fn variant(base: &str, name: &str, extra: &str) -> PathBuf {
    let dir = schedules();
    let text = std::fs::read_to_string(dir.join(base)).unwrap().replace("\"../", &format!("\"{}/../", dir.display()));
    let path = scratch(&format!("schedule_{name}")).join(format!("{name}.toml"));
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
}

/// Runs `schedule` in realtime until a run satisfies `clean` (a noisy shared
/// machine has latency spikes), at most `attempts` times; the clean run and its
/// folder, or what every attempt saw.
fn clean_realtime(schedule: &Path, duration_s: &str, name: &str, attempts: usize, clean: impl Fn(&Value) -> bool) -> Result<(Value, PathBuf), Vec<(u64, u64)>> {
    let mut seen = Vec::new();
    for attempt in 0..attempts {
        let out = scratch(&format!("{name}_{attempt}"));
        let s = run(schedule, "realtime", duration_s, &out);
        assert_eq!(s["timing"]["rt_allocations"], serde_json::json!([0, 0]), "skyloop's loops allocate nothing");
        seen.push((s["timing"]["overruns"].as_u64().unwrap(), s["timing"]["deadline_misses"].as_u64().unwrap()));
        if clean(&s) {
            return Ok((s, out));
        }
    }
    Err(seen)
}

fn no_overruns_or_misses(s: &Value) -> bool {
    s["timing"]["overruns"] == 0 && s["timing"]["deadline_misses"] == 0
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary.json")).unwrap()
}

fn run(schedule: &Path, mode: &str, duration_s: &str, out: &Path) -> Value {
    let o = skyloop(&["run", schedule.to_str().unwrap(), "--mode", mode, "--duration-s", duration_s, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    summary(out)
}

/// `/timing`, `/controller/command` and `/plant/take_up` messages of a recording, read by the Python `mcap` package with its protobuf decoder (`mcap-protobuf-support`).
fn timing_rows(mcap: &Path) -> Vec<Value> {
    let script = r#"
import json, sys
sys.path.insert(0, sys.argv[-1])
from mcap_rows import rows
for encoding, topic, r in rows(sys.argv[1], ["/timing", "/controller/command", "/plant/take_up"]):
    r["topic"] = topic
    r["schema_encoding"] = encoding
    print(json.dumps(r))
"#;
    let o = Command::new("python3").env("PYTHONDONTWRITEBYTECODE", "1").arg("-c").arg(script).arg(mcap).arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests")).output().expect("python3 runs");
    assert!(o.status.success(), "the Python mcap reader failed (scripts/test installs it): {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn lockstep_equals_simulate_bit_for_bit() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("snaking_50kmh.toml");
    let out = scratch("lockstep");
    let s = run(&schedule, "lockstep", "25", &out);
    let sim_dir = scratch("simulate");
    let o = skyloop(&["simulate", schedule.to_str().unwrap(), "--out", sim_dir.to_str().unwrap()]);
    assert!(o.status.success());
    let sim = summary(&sim_dir);
    assert_eq!(s["mode"], "lockstep");
    assert_eq!(s["cycles"], sim["cycles"]);
    // serde_json prints the shortest text that reads back as the same f64, so equal
    // text is equal bits.
    assert_eq!(s["ride"], sim["ride"], "lockstep {}\nsimulate {}", s["ride"], sim["ride"]);
    assert_eq!(s["degraded"], false);
    assert_eq!(s["timing"]["deadline_misses"], 0);
}

#[test]
fn realtime_without_misses_equals_lockstep_and_allocates_nothing() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("ride_grade_b_80kmh.toml");
    let lock = run(&schedule, "lockstep", "1", &scratch("ls1"));
    // A run in which the plant never skipped a period and no command was late is
    // the one that must match: after a skipped period the controller, on its own
    // clock, processes the last frame again, as a time-triggered ECU does.
    let (s, _) = clean_realtime(&schedule, "1", "rt1", 30, no_overruns_or_misses)
        .unwrap_or_else(|seen| panic!("no realtime run without overruns and misses in 30 attempts: (overruns, misses) {seen:?}"));
    assert!(s["timing"]["sched_policy"].as_str().unwrap().starts_with("SCHED_"));
    assert_eq!(s["ride"], lock["ride"]);
    for key in ["wake_latency_us", "e2e_latency_us", "controller_wake_latency_us"] {
        for q in ["p50", "p90", "p99", "p999", "max", "mean"] {
            assert!(s["timing"][key][q].is_number(), "timing.{key}.{q}");
        }
    }
    assert!(s["timing"]["exec_us"]["plant"]["p50"].is_number() && s["timing"]["exec_us"]["controller"]["p50"].is_number());
    assert_eq!(s["recording"]["dropped"], 0);
    assert_eq!(s["recording"]["records"], 1000);
}

#[test]
fn injected_500_us_delay_is_seen_as_500_us() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = variant(
        "ride_grade_b_80kmh.toml",
        "delay",
        "[[inject]]\ntask = \"controller\"\nkind = \"delay\"\nextra_us = 500\nfrom_cycle = 100\nto_cycle = 199\n",
    );
    // Latency spikes of a shared machine can blur one run's figures: up to five
    // runs, the first whose figures all hold passes.
    let mut failures = Vec::new();
    for attempt in 0..5 {
        let out = scratch(&format!("delay_{attempt}"));
        let s = run(&schedule, "realtime", "1", &out);
        match check_delay_run(&s, &out) {
            Ok(()) => return,
            Err(why) => failures.push(why),
        }
    }
    panic!("no run showed the injected delay cleanly: {failures:#?}");
}

/// The checks of one run with 500 us injected into controller cycles 100 to 199.
fn check_delay_run(s: &Value, out: &Path) -> Result<(), String> {
    let ensure = |ok: bool, why: String| if ok { Ok(()) } else { Err(why) };
    assert_eq!(s["cycles"], 1000);
    let rows = timing_rows(&out.join("run.mcap"));
    let timing: Vec<&Value> = rows.iter().filter(|r| r["topic"] == "/timing").collect();
    assert_eq!(timing.len(), 1000);
    assert!(rows.iter().all(|r| r["schema_encoding"] == "protobuf"));
    let exec = |r: &Value| r["controller_exec_us"].as_f64();
    let e2e = |r: &Value| r["e2e_latency_us"].as_f64();
    // Each command's figures, by the controller task cycle that sent it: the cycle
    // `[[inject]]` counts.
    let answered: Vec<&Value> = rows.iter().filter(|r| r["topic"] == "/plant/take_up").collect();
    let frame = |r: &Value| r["task_cycle"].as_u64().unwrap();
    let delayed: Vec<&&Value> = answered.iter().filter(|r| (100..=199).contains(&frame(r))).collect();
    let normal: Vec<&&Value> = answered.iter().filter(|r| { let c = frame(r); c >= 20 && !(100..=199).contains(&c) }).collect();
    // A delayed command the plant never took up was overtaken by the next one, or its
    // task cycle was skipped because the one before ran late, on a busy machine; the
    // run must have counted each such loss as a deadline miss or a skipped period.
    assert_eq!(s["recording"]["take_ups_unrecorded"], 0);
    let timing_take_ups = timing.iter().filter(|r| r["taken_up_task_cycle"].is_u64()).count();
    assert!(answered.len() >= timing_take_ups, "/plant/take_up has every take-up /timing shows, and any second one a cycle had");
    let lost: Vec<u64> = (100..=199).filter(|c| !delayed.iter().any(|r| frame(r) == *c)).collect();
    let misses = s["timing"]["deadline_misses"].as_u64().unwrap();
    let skipped = s["timing"]["controller_skipped_periods"].as_u64().unwrap();
    assert!(lost.len() as u64 <= misses + skipped, "task cycles {lost:?} were never taken up, yet {misses} deadline misses and {skipped} skipped periods");
    ensure(lost.len() <= 5, format!("{} of 100 delayed commands were never taken up: {lost:?}", lost.len()))?;
    // Every delayed cycle took the 500 us on top of its work, and only those did.
    for r in &delayed {
        assert!(exec(r).unwrap() >= 500.0, "{r}");
    }
    // Outside the window nothing took that long, both edges included; scheduling
    // spikes of a shared machine (this one's cyclictest sees 1 ms) are allowed in 1 %.
    let long_at = |c: u64| answered.iter().any(|r| frame(r) == c && exec(r).map(|e| e >= 500.0).unwrap_or(false));
    ensure(!long_at(99) && !long_at(200), "the window starts at 100 and ends at 199".into())?;
    let stray = normal.iter().filter(|r| exec(r).map(|e| e >= 500.0).unwrap_or(false)).count();
    ensure(stray * 100 <= normal.len(), format!("{stray} of {} cycles outside 100 to 199 took 500 us or more", normal.len()))?;
    let d_exec = median(delayed.iter().filter_map(|r| exec(r)).collect()) - median(normal.iter().filter_map(|r| exec(r)).collect());
    let d_e2e = median(delayed.iter().filter_map(|r| e2e(r)).collect()) - median(normal.iter().filter_map(|r| e2e(r)).collect());
    eprintln!("injected 500 us: execution +{d_exec:.1} us, end-to-end +{d_e2e:.1} us (medians)");
    ensure((d_exec - 500.0).abs() < 10.0, format!("execution +{d_exec} us"))?;
    ensure((d_e2e - 500.0).abs() < 30.0, format!("end-to-end +{d_e2e} us"))
}

/// Starts `skyloop run` in realtime for `duration_s` and returns it with the
/// node pids, once they are written.
fn start_run(schedule: &Path, duration_s: &str, out: &Path) -> (std::process::Child, Value) {
    let child = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args(["run", schedule.to_str().unwrap(), "--mode", "realtime", "--duration-s", duration_s, "--out", out.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pids = out.join("pids.json");
    let until = Instant::now() + Duration::from_secs(30);
    while !pids.exists() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    (child, serde_json::from_str(&std::fs::read_to_string(&pids).unwrap()).unwrap())
}

#[test]
fn runs_stopped_by_a_signal_allocate_nothing_in_their_loops() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("snaking_50kmh.toml");
    // Ctrl-C to the supervisor stops both nodes through run control; SIGTERM to
    // the plant stops it from its own signal handler.
    for (target, signal, why) in [("supervisor", "-INT", "stopped by the supervisor"), ("plant", "-TERM", "stopped by a signal")] {
        let out = scratch(&format!("stop_{target}"));
        let (child, pids) = start_run(&schedule, "10", &out);
        std::thread::sleep(Duration::from_millis(1500));
        let pid = if target == "supervisor" { child.id() as u64 } else { pids["plant"].as_u64().unwrap() };
        assert!(Command::new("kill").args([signal, &pid.to_string()]).status().unwrap().success());
        let _ = child.wait_with_output().unwrap();
        let s = summary(&out);
        assert_eq!(s["timing"]["rt_allocations"], serde_json::json!([0, 0]), "{target}: the stop paths allocate nothing");
        let cycles = s["cycles"].as_u64().unwrap();
        assert!(cycles > 500 && cycles < 10_000, "{target}: stopped after {cycles} cycles");
        assert_eq!(s["degraded"], true);
        let events = s["events"].as_array().unwrap();
        assert!(events.iter().any(|e| e["what"] == why), "{target}: {events:?}");
    }
}

#[test]
fn killed_controller_engages_the_plant_failsafe_and_leaves_a_readable_mcap() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("snaking_50kmh.toml");
    let out = scratch("kill");
    let (child, p) = start_run(&schedule, "4", &out);
    let controller_pid = p["controller"].as_u64().unwrap();
    // About 1.5 s into the run (start is 100 ms after both are ready).
    std::thread::sleep(Duration::from_millis(1800));
    assert!(Command::new("kill").args(["-9", &controller_pid.to_string()]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["degraded"], true);
    let ctl = &s["processes"]["controller"];
    assert_eq!(ctl["success"], false);
    assert!(ctl["status"].as_str().unwrap().contains("signal: 9"), "{ctl}");
    let events = s["events"].as_array().unwrap();
    assert!(events.iter().any(|e| e["what"].as_str().unwrap().contains("controller silent")), "{events:?}");
    assert_eq!(s["cycles"], 4000, "the plant went on to the end");
    // The recording opens in a third-party reader and shows the fail-safe after the kill.
    let rows = timing_rows(&out.join("run.mcap"));
    let commands: Vec<&Value> = rows.iter().filter(|r| r["topic"] == "/controller/command").collect();
    assert_eq!(commands.len(), 4000);
    let first_failsafe = commands.iter().position(|r| r["plant_failsafe"] == true).expect("fail-safe recorded");
    assert!(first_failsafe > 1000 && first_failsafe < 3500, "{first_failsafe}");
    assert!(commands[first_failsafe..].iter().all(|r| r["plant_failsafe"] == true));
    // The passive current, as a 32-bit float records it.
    assert!(commands[3999]["current_cmd_a"].as_array().unwrap().iter().all(|c| (c.as_f64().unwrap() - 0.3).abs() < 1e-6));
}

#[test]
fn controller_at_500_hz_answers_every_other_frame() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = variant(
        "snaking_50kmh.toml",
        "multirate",
        "[[realtime.task]]\nname = \"controller\"\nperiod_us = 2000\nphase_us = 200\npriority = 79\ncpu = 0\n",
    );
    // A latency spike that makes the plant skip a period shifts its frames against
    // the controller's clock; a run without overruns or misses is the one to check.
    let (s, out) = clean_realtime(&schedule, "1", "multirate", 30, no_overruns_or_misses)
        .unwrap_or_else(|seen| panic!("no multi-rate run without overruns and misses in 30: (overruns, misses) {seen:?}"));
    assert_eq!(s["cycles"], 1000);
    let rows = timing_rows(&out.join("run.mcap"));
    let take_ups: Vec<(u64, u64)> = rows
        .iter()
        .filter(|r| r["topic"] == "/plant/take_up")
        .map(|r| (r["task_cycle"].as_u64().unwrap(), r["answers_cycle"].as_u64().unwrap()))
        .collect();
    // Controller period j answers frame 2j, and every even frame is answered.
    assert!(take_ups.iter().all(|(task, frame)| *frame == 2 * task), "{:?}", take_ups.iter().find(|(t, f)| *f != 2 * t));
    let mut frames: Vec<u64> = take_ups.iter().map(|t| t.1).collect();
    frames.dedup();
    assert_eq!(frames, (0..500).map(|j| 2 * j).collect::<Vec<u64>>());
    assert!(s["timing"]["command_age_cycles"]["max"].as_f64().unwrap() <= 1.0, "{}", s["timing"]["command_age_cycles"]);
}

#[test]
fn slower_controller_stays_on_its_frames_after_the_plant_skips_a_period() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // Plant cycle 300 overruns by 1.5 ms: with `skip` the plant drops a period and
    // from then on publishes each frame 1 ms later against the controller's clock.
    let schedule = variant(
        "snaking_50kmh.toml",
        "multirate_skip",
        "[[realtime.task]]\nname = \"controller\"\nperiod_us = 2000\nphase_us = 200\npriority = 79\ncpu = 0\n\n\
         [[inject]]\ntask = \"plant\"\nkind = \"delay\"\nextra_us = 1500\nfrom_cycle = 300\nto_cycle = 300\n",
    );
    // The run to judge is one whose only overrun is the injected one.
    let (s, out) = clean_realtime(&schedule, "1", "multirate_skip", 30, |s| s["timing"]["overruns"] == 1 && s["timing"]["deadline_misses"].as_u64().unwrap() <= 10)
        .unwrap_or_else(|seen| panic!("no run with the injected overrun alone in 20: (overruns, misses) {seen:?}"));
    let rows = timing_rows(&out.join("run.mcap"));
    let frames: Vec<u64> = rows.iter().filter(|r| r["topic"] == "/plant/take_up").filter_map(|r| r["answers_cycle"].as_u64()).collect();
    // The controller waits for the even frame the plant counts as due instead of
    // answering the odd one it finds on waking: the misses stay at the overrun.
    let odd = frames.iter().filter(|f| *f % 2 == 1).count();
    let misses = s["timing"]["deadline_misses"].as_u64().unwrap();
    eprintln!("after a skipped plant period: {odd} odd frames answered, {misses} deadline misses");
    // Without the wait for the due frame this was 750 odd frames and 750 misses;
    // a latency spike of this VM elsewhere in the run can cost a few more.
    assert!(odd <= 10, "{odd} odd frames answered");
    assert!(misses <= 10, "{misses} deadline misses");
    assert!(frames.iter().filter(|f| **f > 300 && *f % 2 == 0).count() >= 340, "the even frames after the skip are answered");
}

#[test]
fn every_topic_decodes_in_the_third_party_reader_to_the_run_and_recording_options_hold() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("ride_grade_b_80kmh.toml");
    let out = scratch("protobuf");
    let s = run(&schedule, "lockstep", "5", &out);
    assert_eq!(s["recording"]["encoding"], "protobuf");
    // The Python mcap reader with its protobuf decoder, from the schema in the file alone.
    let script = r#"
import json, math, sys
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
counts, encodings, sq, n, roll = {}, set(), 0.0, 0, 0.0
with open(sys.argv[1], "rb") as f:
    for schema, channel, message, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        encodings.add((schema.encoding, channel.message_encoding))
        if channel.topic == "/plant/state":
            # fixed point: the unit in the field's name is its resolution
            sq += (m.heave_accel_mmps2 * 1e-3) ** 2
            n += 1
            roll = max(roll, abs(m.roll_urad) * 1e-6)
print(json.dumps({"counts": counts, "encodings": sorted(encodings), "heave_rms": math.sqrt(sq / n), "roll_peak": roll}))
"#;
    let o = Command::new("python3").arg("-c").arg(script).arg(out.join("run.mcap")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: Value = serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    for topic in ["/plant/state", "/plant/sensors", "/controller/command", "/timing"] {
        assert_eq!(r["counts"][topic], 5000, "{topic}: {r}");
    }
    assert!(r["counts"]["/plant/take_up"].as_u64().unwrap() >= 4990, "{r}");
    assert_eq!(r["encodings"], serde_json::json!([["protobuf", "protobuf"]]));
    // The summary's figures, summarised on the fly from the plant's doubles, from
    // the recorded fixed-point values: the RMS to 1e-5, the peak to half its 1 urad resolution.
    let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-5;
    assert!(close(r["heave_rms"].as_f64().unwrap(), s["ride"]["body_accel_rms_mps2"].as_f64().unwrap()), "{r} vs {}", s["ride"]);
    let roll_err = (r["roll_peak"].as_f64().unwrap() - s["ride"]["roll_angle_peak_rad"].as_f64().unwrap()).abs();
    assert!(roll_err <= 0.5e-6 + 1e-12, "{r} vs {}", s["ride"]);

    // A preview keeps one cycle in ten; off writes no file and says so.
    let preview = scratch("preview");
    let o = skyloop(&["run", schedule.to_str().unwrap(), "--mode", "lockstep", "--duration-s", "5", "--record", "preview", "--out", preview.to_str().unwrap()]);
    assert!(o.status.success());
    let p = summary(&preview);
    assert_eq!((p["recording"]["every_cycles"].as_u64(), p["recording"]["records"].as_u64()), (Some(10), Some(500)), "{}", p["recording"]);
    let off = scratch("off");
    let o = skyloop(&["run", schedule.to_str().unwrap(), "--mode", "lockstep", "--duration-s", "5", "--record", "off", "--out", off.to_str().unwrap()]);
    assert!(o.status.success());
    let f = summary(&off);
    assert!(f["recording"]["file"].is_null() && !off.join("run.mcap").exists(), "{}", f["recording"]);
    // Recording changes nothing of the run itself.
    assert_eq!(f["ride"], s["ride"]);
}

#[test]
fn a_frame_triggered_controller_answers_each_frame_on_its_arrival() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("ride_grade_b_80kmh.toml");
    let frame = r#"realtime.task=[{name="controller",period_us=1000,trigger="frame"}]"#;
    let go = |mode: &str, set: &[&str], out: &Path| -> Value {
        let mut args = vec!["run", schedule.to_str().unwrap(), "--mode", mode, "--duration-s", "3", "--set", "realtime.floor_s=0", "--out", out.to_str().unwrap()];
        for s in set {
            args.extend(["--set", s]);
        }
        let o = skyloop(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        summary(out)
    };
    let s = go("realtime", &[frame], &scratch("frame_rt"));
    // Woken by the frame, not at a 200 us phase: the end-to-end latency is the
    // round trip plus compute, below the phase a time-triggered task must wait.
    let e2e = &s["timing"]["e2e_latency_us"];
    assert!(e2e["p50"].as_f64().unwrap() < 200.0, "{e2e}");
    assert!(e2e["count"].as_u64().unwrap() >= 2970, "nearly every frame answered: {e2e}");
    assert!(s["timing"]["deadline_misses"].as_u64().unwrap() <= 30, "{}", s["timing"]);
    // The controller's wake-up latency is counted from the frame's publication.
    assert!(s["timing"]["controller_wake_latency_us"]["count"].as_u64().unwrap() >= 2990);
    // Lockstep ignores the trigger: the same figures as without it.
    let a = go("lockstep", &[frame], &scratch("frame_ls"));
    let b = go("lockstep", &[], &scratch("time_ls"));
    assert_eq!(a["ride"], b["ride"]);
    // Over CAN there is no event to wake on: refused before the run.
    let o = skyloop(&["run", schedule.to_str().unwrap(), "--transport", "can", "--set", frame, "--out", scratch("frame_can").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("it needs transport = \"shm\""), "{}", String::from_utf8_lossy(&o.stderr));
}

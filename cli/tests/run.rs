//! `skyloop run`: two real processes over real iceoryx2 shared memory, in
//! realtime and lockstep, checked against `skyloop simulate`, against injected
//! known delays, against a controller killed, stopped or slowed mid-run, and
//! against `skyloop replay` of the same run. The recordings are read back with
//! the Python `mcap` package, a reader that knows nothing of skyloop.
//!
//! Nothing here needs a quiet machine: a realtime run's misses and overruns
//! are whatever the machine gives, and what is asserted holds for any of them
//! (the run replays bit for bit; the decisions it wrote are consistent).

mod common;

use common::{schedules, scratch, skyloop, summary};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde_json::Value;
use skyloop_runtime::decisions::{ControllerDecision, PlantDecision};

/// Real-time runs share two cores: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// A variant of a shipped schedule in a scratch folder, its parameter paths
/// made absolute so they resolve from there.
fn variant(base: &str, name: &str, extra: &str) -> PathBuf {
    let dir = schedules();
    let text = std::fs::read_to_string(dir.join(base))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", dir.display()));
    let path = scratch(&format!("schedule_{name}")).join(format!("{name}.toml"));
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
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
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("replay/summary.json")).unwrap())
            .unwrap();
    assert_eq!(r["ride"], summary(dir)["ride"]);
    // The picture of what the clock decided, a PNG.
    let png = std::fs::read(dir.join("replay/timeline.png")).unwrap();
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "timeline.png: {} bytes",
        png.len()
    );
}

/// The cycles the plant of the run in `dir` has run, once at least `n` or
/// when `limit` has passed: its decision file counts them as they go.
fn cycles_run_by(dir: &Path, n: usize, limit: Duration) -> usize {
    let file = dir.join(skyloop_runtime::decisions::PLANT_FILE);
    let until = Instant::now() + limit;
    loop {
        let seen = skyloop_runtime::decisions::read::<PlantDecision>(&file).map_or(0, |d| d.len());
        if seen >= n || Instant::now() > until {
            return seen;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The decisions a run's nodes wrote.
fn decisions(dir: &Path) -> (Vec<PlantDecision>, Vec<ControllerDecision>) {
    (
        skyloop_runtime::decisions::read(&dir.join(skyloop_runtime::decisions::PLANT_FILE))
            .unwrap(),
        skyloop_runtime::decisions::read(&dir.join(skyloop_runtime::decisions::CONTROLLER_FILE))
            .unwrap(),
    )
}

fn run(schedule: &Path, mode: &str, duration_s: &str, out: &Path) -> Value {
    let o = skyloop(&[
        "run",
        schedule.to_str().unwrap(),
        "--mode",
        mode,
        "--duration-s",
        duration_s,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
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
    let o = Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg("-c")
        .arg(script)
        .arg(mcap)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests"))
        .output()
        .expect("python3 runs");
    assert!(
        o.status.success(),
        "the Python mcap reader failed (scripts/test installs it): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn median(v: Vec<f64>) -> f64 {
    quantile(v, 0.5)
}

/// The `q` quantile of `v` (nearest rank). A low one is what a noisy machine
/// leaves alone: a host that steals the CPU stretches some cycles, never shortens one.
fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 * q) as usize).min(v.len() - 1)]
}

#[test]
fn lockstep_equals_simulate_bit_for_bit() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("snaking_50kmh.toml");
    let out = scratch("lockstep");
    let s = run(&schedule, "lockstep", "25", &out);
    let sim_dir = scratch("simulate");
    let o = skyloop(&[
        "simulate",
        schedule.to_str().unwrap(),
        "--out",
        sim_dir.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let sim = summary(&sim_dir);
    assert_eq!(s["mode"], "lockstep");
    assert_eq!(s["cycles"], sim["cycles"]);
    // serde_json prints the shortest text that reads back as the same f64, so equal
    // text is equal bits.
    assert_eq!(
        s["ride"], sim["ride"],
        "lockstep {}\nsimulate {}",
        s["ride"], sim["ride"]
    );
    assert_eq!(s["degraded"], false);
    assert_eq!(s["timing"]["deadline_misses"], 0);
}

#[test]
fn every_realtime_run_replays_bit_for_bit_and_allocates_nothing() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // Misses and overruns made certain, besides whatever this machine adds:
    // 1.5 ms more controller work on cycles 100 to 149, 2.5 ms more plant work on 500 to 505.
    let schedule = variant(
        "ride_grade_b_80kmh.toml",
        "replay",
        "[[inject]]\ntask = \"controller\"\nkind = \"delay\"\nextra_us = 1500\nfrom_cycle = 100\nto_cycle = 149\n\n\
         [[inject]]\ntask = \"plant\"\nkind = \"delay\"\nextra_us = 2500\nfrom_cycle = 500\nto_cycle = 505\n",
    );
    let out = scratch("rt_replay");
    let s = run(&schedule, "realtime", "1", &out);
    assert_eq!(
        s["timing"]["rt_allocations"],
        serde_json::json!({"plant": 0, "controller": 0}),
        "skyloop's loops allocate nothing"
    );
    assert!(s["timing"]["sched_policy"]
        .as_str()
        .unwrap()
        .starts_with("SCHED_"));
    let (misses, overruns) = (
        s["timing"]["deadline_misses"].as_u64().unwrap(),
        s["timing"]["overruns"].as_u64().unwrap(),
    );
    assert!(
        misses >= 1 && overruns >= 1,
        "the injected delays must show: {misses} misses, {overruns} overruns"
    );
    eprintln!("realtime run with {misses} misses and {overruns} overruns");
    replays_bit_for_bit(&out);
    // The decisions say the same as the summary.
    let (plant, _) = decisions(&out);
    assert_eq!(plant.len(), 1000);
    assert_eq!(
        plant
            .iter()
            .filter(|d| d.has(PlantDecision::DEADLINE_MISS))
            .count() as u64,
        misses
    );
    assert_eq!(
        plant
            .iter()
            .filter(|d| d.has(PlantDecision::OVERRUN))
            .count() as u64,
        overruns
    );
    assert!(
        (500..=505).any(|k| plant[k].has(PlantDecision::OVERRUN)),
        "the injected plant delay overran"
    );
    for key in [
        "wake_latency_us",
        "e2e_latency_us",
        "controller_wake_latency_us",
    ] {
        for q in ["p50", "p90", "p99", "p999", "max", "mean"] {
            assert!(s["timing"][key][q].is_number(), "timing.{key}.{q}");
        }
    }
    assert!(
        s["timing"]["exec_us"]["plant"]["p50"].is_number()
            && s["timing"]["exec_us"]["controller"]["p50"].is_number()
    );
    assert_eq!(s["recording"]["dropped"], 0);
    assert_eq!(s["recording"]["records"], 1000);
    // A replay that is fed another run's decisions says where it leaves them.
    let other = scratch("rt_replay_other");
    run(
        &schedules().join("ride_grade_b_80kmh.toml"),
        "realtime",
        "1",
        &other,
    );
    std::fs::copy(
        other.join("controller.decisions"),
        out.join("controller.decisions"),
    )
    .unwrap();
    let o = skyloop(&["replay", out.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("DIFFERS"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn injected_500_us_delay_is_seen_as_500_us() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = variant(
        "ride_grade_b_80kmh.toml",
        "delay",
        "[[inject]]\ntask = \"controller\"\nkind = \"delay\"\nextra_us = 500\nfrom_cycle = 100\nto_cycle = 199\n",
    );
    let out = scratch("delay");
    let s = run(&schedule, "realtime", "1", &out);
    check_delay_run(&s, &out);
    replays_bit_for_bit(&out);
}

/// The checks of one run with 500 us injected into controller cycles 100 to 199.
fn check_delay_run(s: &Value, out: &Path) {
    assert_eq!(s["cycles"], 1000);
    let rows = timing_rows(&out.join("run.mcap"));
    let timing: Vec<&Value> = rows.iter().filter(|r| r["topic"] == "/timing").collect();
    assert_eq!(timing.len(), 1000);
    assert!(rows.iter().all(|r| r["schema_encoding"] == "protobuf"));
    let exec = |r: &Value| r["controller_exec_us"].as_f64();
    let e2e = |r: &Value| r["e2e_latency_us"].as_f64();
    // Each command's figures, by the controller task cycle that sent it: the cycle
    // `[[inject]]` counts.
    let answered: Vec<&Value> = rows
        .iter()
        .filter(|r| r["topic"] == "/plant/take_up")
        .collect();
    let frame = |r: &Value| r["task_cycle"].as_u64().unwrap();
    let delayed: Vec<&&Value> = answered
        .iter()
        .filter(|r| (100..=199).contains(&frame(r)))
        .collect();
    let normal: Vec<&&Value> = answered
        .iter()
        .filter(|r| {
            let c = frame(r);
            c >= 20 && !(100..=199).contains(&c)
        })
        .collect();
    // A delayed command the plant never took up was overtaken by the next one, or its
    // task cycle was skipped because the one before ran late, on a busy machine; the
    // run must have counted each such loss as a deadline miss or a skipped period.
    assert_eq!(s["recording"]["take_ups_unrecorded"], 0);
    let timing_take_ups = timing
        .iter()
        .filter(|r| r["taken_up_task_cycle"].is_u64())
        .count();
    assert!(
        answered.len() >= timing_take_ups,
        "/plant/take_up has every take-up /timing shows, and any second one a cycle had"
    );
    let lost: Vec<u64> = (100..=199)
        .filter(|c| !delayed.iter().any(|r| frame(r) == *c))
        .collect();
    let misses = s["timing"]["deadline_misses"].as_u64().unwrap();
    let skipped = s["timing"]["controller_skipped_periods"].as_u64().unwrap();
    assert!(lost.len() as u64 <= misses + skipped, "task cycles {lost:?} were never taken up, yet {misses} deadline misses and {skipped} skipped periods");
    // Every delayed cycle took the 500 us on top of its work.
    for r in &delayed {
        assert!(exec(r).unwrap() >= 500.0, "{r}");
    }
    // The window starts at 100 and ends at 199: the five cycles on either side
    // of it took their usual time (their median; one may meet a latency spike).
    let edge = |cycles: std::ops::RangeInclusive<u64>| {
        median(
            answered
                .iter()
                .filter(|r| cycles.contains(&frame(r)))
                .filter_map(|r| exec(r))
                .collect(),
        )
    };
    assert!(
        edge(95..=99) < 500.0 && edge(200..=204) < 500.0,
        "edges: {} and {} us",
        edge(95..=99),
        edge(200..=204)
    );
    let shift = |q: f64, f: &dyn Fn(&Value) -> Option<f64>| {
        quantile(delayed.iter().filter_map(|r| f(r)).collect(), q)
            - quantile(normal.iter().filter_map(|r| f(r)).collect(), q)
    };
    let (m_exec, m_e2e) = (shift(0.5, &exec), shift(0.5, &e2e));
    eprintln!("injected 500 us: execution +{m_exec:.1} us, end-to-end +{m_e2e:.1} us (medians)");
    // Held at the lower decile, which a machine whose host steals time leaves
    // alone (medians moved by 13 us on such a VM): execution to 2 %; end to end,
    // which adds both nodes' wake-ups around the delay, to 10 %.
    let (d_exec, d_e2e) = (shift(0.1, &exec), shift(0.1, &e2e));
    eprintln!(
        "injected 500 us: execution +{d_exec:.1} us, end-to-end +{d_e2e:.1} us (lower deciles)"
    );
    assert!((d_exec - 500.0).abs() < 10.0, "execution +{d_exec} us");
    assert!((d_e2e - 500.0).abs() < 50.0, "end-to-end +{d_e2e} us");
}

/// Starts `skyloop run` in realtime for `duration_s` and returns it with the
/// node pids, once they are written.
fn start_run(schedule: &Path, duration_s: &str, out: &Path) -> (std::process::Child, Value) {
    let child = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args([
            "run",
            schedule.to_str().unwrap(),
            "--mode",
            "realtime",
            "--duration-s",
            duration_s,
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pids = out.join("pids.json");
    let until = Instant::now() + Duration::from_secs(30);
    while !pids.exists() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    (
        child,
        serde_json::from_str(&std::fs::read_to_string(&pids).unwrap()).unwrap(),
    )
}

#[test]
fn runs_stopped_by_a_signal_allocate_nothing_in_their_loops() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("snaking_50kmh.toml");
    // Ctrl-C to the supervisor stops both nodes through run control; SIGTERM to
    // the plant stops it from its own signal handler.
    for (target, signal, why) in [
        ("supervisor", "-INT", "stopped by the supervisor"),
        ("plant", "-TERM", "stopped by a signal"),
    ] {
        let out = scratch(&format!("stop_{target}"));
        let (child, pids) = start_run(&schedule, "10", &out);
        // The signal comes once the loop has run 500 cycles, as its decision
        // file counts them, whatever the machine's pace.
        let seen = cycles_run_by(&out, 500, Duration::from_secs(60));
        assert!(seen >= 500, "{target}: the loop ran {seen} cycles in 60 s");
        let pid = if target == "supervisor" {
            child.id() as u64
        } else {
            pids["plant"].as_u64().unwrap()
        };
        assert!(Command::new("kill")
            .args([signal, &pid.to_string()])
            .status()
            .unwrap()
            .success());
        let _ = child.wait_with_output().unwrap();
        let s = summary(&out);
        assert_eq!(
            s["timing"]["rt_allocations"],
            serde_json::json!({"plant": 0, "controller": 0}),
            "{target}: the stop paths allocate nothing"
        );
        let cycles = s["cycles"].as_u64().unwrap();
        assert!(
            cycles >= seen as u64 && cycles < 10_000,
            "{target}: stopped after {cycles} cycles, signalled after {seen} of 10000"
        );
        assert_eq!(s["degraded"], true);
        let events = s["events"].as_array().unwrap();
        assert!(
            events.iter().any(|e| e["what"] == why),
            "{target}: {events:?}"
        );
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
    assert!(Command::new("kill")
        .args(["-9", &controller_pid.to_string()])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["degraded"], true);
    let ctl = &s["processes"]["controller"];
    assert_eq!(ctl["success"], false);
    assert!(
        ctl["status"].as_str().unwrap().contains("signal: 9"),
        "{ctl}"
    );
    let events = s["events"].as_array().unwrap();
    assert!(
        events
            .iter()
            .any(|e| e["what"].as_str().unwrap().contains("controller silent")),
        "{events:?}"
    );
    assert_eq!(s["cycles"], 4000, "the plant went on to the end");
    // The recording opens in a third-party reader and shows the fail-safe after the kill.
    let rows = timing_rows(&out.join("run.mcap"));
    let commands: Vec<&Value> = rows
        .iter()
        .filter(|r| r["topic"] == "/controller/command")
        .collect();
    assert_eq!(commands.len(), 4000);
    // From the kill to the end: a latency spike before it may engage the fail-safe briefly too.
    let last_normal = commands
        .iter()
        .rposition(|r| r["plant_failsafe"] != true)
        .expect("commands before the kill");
    let held_from = last_normal + 1;
    assert!(
        held_from > 1000 && held_from < 3500,
        "the fail-safe holds from cycle {held_from} to the end"
    );
    // The passive current, as a 32-bit float records it.
    assert!(commands[3999]["current_cmd_a"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| (c.as_f64().unwrap() - 0.3).abs() < 1e-6));
    // The controller's decisions up to its death survived the SIGKILL: the run replays.
    replays_bit_for_bit(&out);
}

#[test]
fn controller_at_500_hz_answers_every_other_frame() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = variant(
        "snaking_50kmh.toml",
        "multirate",
        "[[realtime.task]]\nname = \"controller\"\nperiod_us = 2000\nphase_us = 200\npriority = 79\ncpu = 0\n",
    );
    let out = scratch("multirate");
    let s = run(&schedule, "realtime", "1", &out);
    assert_eq!(s["cycles"], 1000);
    replays_bit_for_bit(&out);
    check_multirate(&out, &s);
}

/// What a controller at half the plant's rate does on any machine, from the
/// decisions both nodes wrote: the plant judges only the even frames due, and
/// the controller answers an odd frame only after waiting for the even one
/// until its margin.
fn check_multirate(out: &Path, s: &Value) -> (usize, usize) {
    let (plant, controller) = decisions(out);
    for (k, d) in plant.iter().enumerate() {
        if d.has(PlantDecision::DEADLINE_MISS) {
            assert_eq!(
                (k - 1) % 2,
                0,
                "cycle {k}: a miss judged on the odd frame {}",
                k - 1
            );
        }
    }
    let fresh: Vec<&ControllerDecision> = controller.iter().filter(|d| d.fresh).collect();
    let odd: Vec<&&ControllerDecision> = fresh.iter().filter(|d| d.frame_cycle % 2 == 1).collect();
    assert!(
        odd.iter().all(|d| d.made_do),
        "an odd frame answered without waiting for the even one: {:?}",
        odd.iter().find(|d| !d.made_do)
    );
    // Each command the plant took answers a frame it had sent, and one the controller processed.
    for (k, d) in plant.iter().enumerate() {
        if d.taken_answers != u64::MAX {
            assert!(
                d.taken_answers < k as u64,
                "cycle {k} took an answer to frame {}",
                d.taken_answers
            );
            assert!(
                controller
                    .iter()
                    .any(|c| c.task_cycle == d.taken_tag && c.frame_cycle == d.taken_answers),
                "cycle {k}: {d:?}"
            );
        }
    }
    let misses = s["timing"]["deadline_misses"].as_u64().unwrap();
    eprintln!(
        "500 Hz controller: {} fresh frames, {} odd (made do), {misses} misses",
        fresh.len(),
        odd.len()
    );
    (fresh.len(), odd.len())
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
    let out = scratch("multirate_skip");
    let s = run(&schedule, "realtime", "1", &out);
    let (plant, _) = decisions(&out);
    assert!(
        plant[300].has(PlantDecision::OVERRUN) && plant[300].skipped_periods >= 1,
        "the injected overrun skipped a period: {:?}",
        plant[300]
    );
    replays_bit_for_bit(&out);
    // After the skip the controller waits for the even frame the plant counts as
    // due instead of answering the odd one it finds on waking (without that wait
    // this was 750 odd frames and 750 misses): an odd frame only after the wait.
    let (fresh, odd) = check_multirate(&out, &s);
    assert!(fresh > odd, "{fresh} frames answered, {odd} of them odd");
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
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(out.join("run.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: Value = serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    for topic in [
        "/plant/state",
        "/plant/sensors",
        "/controller/command",
        "/timing",
    ] {
        assert_eq!(r["counts"][topic], 5000, "{topic}: {r}");
    }
    assert!(
        r["counts"]["/plant/take_up"].as_u64().unwrap() >= 4990,
        "{r}"
    );
    assert_eq!(
        r["encodings"],
        serde_json::json!([["protobuf", "protobuf"]])
    );
    // The summary's figures, summarised on the fly from the plant's doubles, from
    // the recorded fixed-point values: the RMS to 1e-5, the peak to half its 1 urad resolution.
    let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-5;
    assert!(
        close(
            r["heave_rms"].as_f64().unwrap(),
            s["ride"]["body_accel_rms_mps2"].as_f64().unwrap()
        ),
        "{r} vs {}",
        s["ride"]
    );
    let roll_err = (r["roll_peak"].as_f64().unwrap()
        - s["ride"]["roll_angle_peak_rad"].as_f64().unwrap())
    .abs();
    assert!(roll_err <= 0.5e-6 + 1e-12, "{r} vs {}", s["ride"]);

    // A preview keeps one cycle in ten; off writes no file and says so.
    let preview = scratch("preview");
    let o = skyloop(&[
        "run",
        schedule.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration-s",
        "5",
        "--record",
        "preview",
        "--out",
        preview.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let p = summary(&preview);
    assert_eq!(
        (
            p["recording"]["every_cycles"].as_u64(),
            p["recording"]["records"].as_u64()
        ),
        (Some(10), Some(500)),
        "{}",
        p["recording"]
    );
    let off = scratch("off");
    let o = skyloop(&[
        "run",
        schedule.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration-s",
        "5",
        "--record",
        "off",
        "--out",
        off.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let f = summary(&off);
    assert!(
        f["recording"]["file"].is_null() && !off.join("run.mcap").exists(),
        "{}",
        f["recording"]
    );
    // Recording changes nothing of the run itself.
    assert_eq!(f["ride"], s["ride"]);
}

#[test]
fn a_frame_triggered_controller_answers_each_frame_on_its_arrival() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("ride_grade_b_80kmh.toml");
    let frame = r#"realtime.task=[{name="controller",period_us=1000,trigger="frame"}]"#;
    let go = |mode: &str, set: &[&str], out: &Path| -> Value {
        let mut args = vec![
            "run",
            schedule.to_str().unwrap(),
            "--mode",
            mode,
            "--duration-s",
            "3",
            "--out",
            out.to_str().unwrap(),
        ];
        for s in set {
            args.extend(["--set", s]);
        }
        let o = skyloop(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        summary(out)
    };
    let rt_out = scratch("frame_rt");
    let s = go("realtime", &[frame, "realtime.floor_s=0.5"], &rt_out);
    // Woken by the frame, not at a 200 us phase: the end-to-end latency is the
    // round trip plus compute, below the phase a time-triggered task must wait,
    // beyond what this machine's own wake-up latency (its floor, measured
    // just before) adds.
    // A time-triggered task at a 200 us phase answers no frame sooner than
    // that; this one answers most well before. Held at the lower decile of the
    // take-ups, which a host that steals time (p50 340 us seen in such a
    // minute) leaves alone.
    let e2e = &s["timing"]["e2e_latency_us"];
    let floor_p50 = s["floor"]["wake_latency_us"]["p50"].as_f64().unwrap();
    let rows = timing_rows(&rt_out.join("run.mcap"));
    let take_ups: Vec<f64> = rows
        .iter()
        .filter(|r| r["topic"] == "/plant/take_up")
        .filter_map(|r| r["e2e_latency_us"].as_f64())
        .collect();
    let p10 = quantile(take_ups, 0.1);
    eprintln!("frame-triggered: end-to-end p10 {p10:.1} us, {e2e}, floor p50 {floor_p50} us");
    assert!(
        p10 < 200.0,
        "end-to-end p10 {p10} us; {e2e}, floor p50 {floor_p50} us"
    );
    // Every frame is answered in time or counted as a miss.
    let misses = s["timing"]["deadline_misses"].as_u64().unwrap();
    assert!(
        e2e["count"].as_u64().unwrap() + misses >= 2999,
        "{e2e}, {misses} misses"
    );
    // The controller's wake-up latency is counted from the frame's publication.
    assert!(
        s["timing"]["controller_wake_latency_us"]["count"]
            .as_u64()
            .unwrap()
            > 0
    );
    replays_bit_for_bit(&rt_out);
    // Lockstep ignores the trigger: the same figures as without it.
    let a = go("lockstep", &[frame], &scratch("frame_ls"));
    let b = go("lockstep", &[], &scratch("time_ls"));
    assert_eq!(a["ride"], b["ride"]);
    // Over CAN there is no event to wake on: refused before the run.
    let o = skyloop(&[
        "run",
        schedule.to_str().unwrap(),
        "--transport",
        "can",
        "--set",
        frame,
        "--out",
        scratch("frame_can").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("it needs transport = \"shm\""),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The controller's pid once the run has written it.
/// Returns once the plant has stepped: its first decision (`plant.decisions`,
/// after the 32-byte header) holds the state's hash, at byte 24 of the record.
fn wait_for_the_first_step(out: &Path) {
    use std::io::{Read, Seek, SeekFrom};
    let path = out.join("plant.decisions");
    let until = Instant::now() + Duration::from_secs(60);
    while Instant::now() < until {
        let mut hash = [0u8; 8];
        let stepped = std::fs::File::open(&path).is_ok_and(|mut f| {
            f.seek(SeekFrom::Start(32 + 24)).is_ok()
                && f.read_exact(&mut hash).is_ok()
                && hash != [0; 8]
        });
        if stepped {
            return;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!("the plant of {} never stepped", out.display());
}

fn controller_pid(out: &Path) -> u64 {
    let pids = out.join("pids.json");
    let until = Instant::now() + Duration::from_secs(30);
    while Instant::now() < until {
        if let Some(p) = std::fs::read_to_string(&pids)
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        {
            return p["controller"].as_u64().unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("no pids.json in {}", out.display());
}

#[test]
fn lockstep_waits_for_a_stopped_or_slowed_controller_and_gives_the_same_result() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("ride_grade_b_80kmh.toml");
    let go = |name: &str, set: &[&str], stop_controller: bool| -> Value {
        let out = scratch(name);
        let mut args = vec![
            "run".to_string(),
            schedule.display().to_string(),
            "--mode".into(),
            "lockstep".into(),
            "--out".into(),
            out.display().to_string(),
        ];
        for s in set {
            args.extend(["--set".to_string(), s.to_string()]);
        }
        let mut child = Command::new(env!("CARGO_BIN_EXE_skyloop"))
            .args(&args)
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        if stop_controller {
            // Stopped for 2 s while the slowed start of the loop is under way:
            // from the plant's first step on, however long a loaded machine
            // takes to get there.
            let pid = controller_pid(&out).to_string();
            wait_for_the_first_step(&out);
            assert!(Command::new("kill")
                .args(["-STOP", &pid])
                .status()
                .unwrap()
                .success());
            std::thread::sleep(Duration::from_secs(2));
            assert!(Command::new("kill")
                .args(["-CONT", &pid])
                .status()
                .unwrap()
                .success());
        }
        assert!(child.wait().unwrap().success());
        summary(&out)
    };
    // 5 ms more controller work in each of its first 400 periods: 2 s of waiting.
    let slow =
        r#"inject=[{task="controller",kind="delay",extra_us=5000,from_cycle=0,to_cycle=399}]"#;
    let plain = go("ls_plain", &[], false);
    let slowed = go("ls_slowed", &[slow], false);
    let stopped = go("ls_stopped", &[slow], true);
    for (name, s) in [("slowed", &slowed), ("stopped", &stopped)] {
        assert_eq!(s["ride"], plain["ride"], "{name}");
        for key in [
            "cycles",
            "failsafe_cycles",
            "plant_failsafe_cycles",
            "degraded",
            "events",
        ] {
            assert_eq!(s[key], plain[key], "{name}: {key}");
        }
        assert_eq!(s["timing"]["deadline_misses"], 0, "{name}");
    }
    let loop_s = |s: &Value| s["phases"]["loop_s"].as_f64().unwrap();
    eprintln!(
        "lockstep loop: {:.2} s plain, {:.2} s slowed, {:.2} s slowed and stopped",
        loop_s(&plain),
        loop_s(&slowed),
        loop_s(&stopped)
    );
    assert!(loop_s(&slowed) >= 2.0, "the injected delay was waited for");
    assert!(
        loop_s(&stopped) >= loop_s(&slowed) + 1.5,
        "the 2 s stop fell inside the loop"
    );
}

#[test]
fn lockstep_stops_with_an_error_when_the_controller_dies_or_falls_silent() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = schedules().join("ride_grade_b_80kmh.toml");
    // Killed at its period 1000: the plant stops there, it never goes on under its fail-safe.
    let out = scratch("ls_killed");
    let o = skyloop(&[
        "run",
        schedule.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--set",
        r#"inject=[{task="controller",kind="kill",at_cycle=1000}]"#,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("lockstep stopped: the controller process") && err.contains("SIGKILL"),
        "{err}"
    );
    let s = summary(&out);
    assert_eq!(
        s["plant_failsafe_cycles"], 0,
        "no cycle ran without the controller"
    );
    assert!(s["cycles"].as_u64().unwrap() <= 1001, "{}", s["cycles"]);
    assert!(
        s["degraded_reasons"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r.as_str().unwrap().starts_with("lockstep stopped")),
        "{}",
        s["degraded_reasons"]
    );
    // Stopped for good: after run.lockstep_silence_s the run ends with an error naming the silent side.
    let out = scratch("ls_silent");
    let child = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args([
            "run",
            schedule.to_str().unwrap(),
            "--mode",
            "lockstep",
            "--set",
            "run.lockstep_silence_s=1",
            "--set",
            r#"inject=[{task="controller",kind="delay",extra_us=5000,from_cycle=0,to_cycle=999}]"#,
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = controller_pid(&out).to_string();
    std::thread::sleep(Duration::from_millis(300));
    assert!(Command::new("kill")
        .args(["-STOP", &pid])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    let _ = Command::new("kill").args(["-KILL", &pid]).status();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("the controller gave no answer for 1.0 s in lockstep"),
        "{err}"
    );
    let s = summary(&out);
    assert_eq!(s["plant_failsafe_cycles"], 0);
    assert_eq!(s["timing"]["deadline_misses"], 0);
}

#[test]
fn a_schedules_run_table_holds_unless_a_flag_names_its_key() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let schedule = variant(
        "ride_grade_b_80kmh.toml",
        "run_table",
        "[run]\nmode = \"lockstep\"\nduration_s = 0.5\n",
    );
    let go = |flags: &[&str], name: &str| -> Value {
        let out = scratch(name);
        let mut args = vec![
            "run",
            schedule.to_str().unwrap(),
            "--record",
            "off",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(flags);
        let o = skyloop(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        summary(&out)
    };
    let s = go(&[], "run_table_plain");
    assert_eq!(
        (s["mode"].as_str(), s["cycles"].as_u64()),
        (Some("lockstep"), Some(500)),
        "the table's mode and length"
    );
    // --duration-s names one key: the table's mode stands.
    let s = go(&["--duration-s", "0.2"], "run_table_duration");
    assert_eq!(
        (s["mode"].as_str(), s["cycles"].as_u64()),
        (Some("lockstep"), Some(200))
    );
    let s = go(
        &["--mode", "realtime", "--set", "realtime.floor_s=0"],
        "run_table_mode",
    );
    assert_eq!(
        (s["mode"].as_str(), s["cycles"].as_u64()),
        (Some("realtime"), Some(500))
    );
}

/// The digests of a short lockstep run that every machine must give: the
/// ride figures' JSON and the recorded state, sensor and command messages
/// (the topics with wall-clock figures, `/timing` and `/plant/take_up`, left out).
/// They hold for x86_64-unknown-linux-gnu release builds of this Cargo.lock
/// on glibc's libm; a change to the physics, the controller, the weights or
/// the encoding changes them on purpose: then update both here and say why.
/// Last changed with the NN-PID's roll-rate gate, its sky-hook roll moment
/// shared when cornering, and weights retrained on the envelope.
const GOLDEN_RIDE: &str = "1ec8f2ef653828ee";
const GOLDEN_MESSAGES: &str = "db412e0bd98bcb58";

#[test]
fn a_short_lockstep_run_gives_the_golden_digests() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = scratch("golden");
    run(
        &schedules().join("ride_grade_b_80kmh.toml"),
        "lockstep",
        "2",
        &out,
    );
    let script = r#"
import hashlib, json, sys
from mcap.reader import make_reader
d = sys.argv[1]
ride = json.dumps(json.load(open(d + "/summary.json"))["ride"], sort_keys=True)
rows = []
with open(d + "/run.mcap", "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(topics=["/plant/state", "/plant/sensors", "/controller/command"]):
        rows.append((message.log_time, channel.topic, message.data))
rows.sort()
h = hashlib.sha256()
for t, topic, data in rows:
    h.update(topic.encode()); h.update(t.to_bytes(8, "little")); h.update(len(data).to_bytes(4, "little")); h.update(data)
print(hashlib.sha256(ride.encode()).hexdigest()[:16], h.hexdigest()[:16], len(rows))
"#;
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let got: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(
        got,
        [GOLDEN_RIDE, GOLDEN_MESSAGES, "6000"],
        "digests of ride and messages, and the message count"
    );
}

#[test]
fn a_constant_law_holds_its_currents_in_lockstep_as_in_simulate() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = schedules();
    let text = std::fs::read_to_string(dir.join("ride_grade_b_80kmh.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", dir.display()));
    let constant = text.replacen(
        "law = \"nnpid\"",
        "law = \"constant\"\ncurrents_a = [0.5, 1.0, 1.5, 2.0]",
        1,
    );
    assert_ne!(constant, text);
    let schedule = scratch("schedule_constant").join("constant.toml");
    std::fs::write(&schedule, &constant).unwrap();
    let out = scratch("constant");
    let s = run(&schedule, "lockstep", "2", &out);
    assert_eq!(
        (s["controller"].as_str(), s["failsafe_cycles"].as_u64()),
        (Some("constant"), Some(0))
    );
    // The currents the plant applied, read back by a third-party reader: the
    // passive current until the first command, the constants from then on.
    let rows = timing_rows(&out.join("run.mcap"));
    let applied: Vec<Vec<f64>> = rows
        .iter()
        .filter(|r| r["topic"] == "/controller/command")
        .map(|r| {
            r["current_cmd_a"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_f64().unwrap())
                .collect()
        })
        .collect();
    assert_eq!(applied.len(), 2000);
    let first = applied
        .iter()
        .position(|a| a != &[0.3; 4])
        .expect("a command was applied");
    assert!(first <= 2, "the first command applied at cycle {first}");
    for (k, a) in applied.iter().enumerate().skip(first) {
        // The recording keeps currents to 1 uA.
        assert!(
            a.iter()
                .zip([0.5, 1.0, 1.5, 2.0])
                .all(|(x, y)| (x - y).abs() < 1e-6),
            "cycle {k}: {a:?}"
        );
    }
    // The same law in one process gives the same ride, bit for bit (cut to the
    // same 2 s of the same road: `[run] duration_s`, as `--duration-s` does).
    let short = scratch("schedule_constant_2s").join("constant.toml");
    std::fs::write(&short, format!("{constant}\n[run]\nduration_s = 2.0\n")).unwrap();
    let sim_dir = scratch("constant_simulate");
    let o = skyloop(&[
        "simulate",
        short.to_str().unwrap(),
        "--out",
        sim_dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(s["ride"], summary(&sim_dir)["ride"]);
    // A constant law without its currents, with one out of range, or currents for another law: refused naming the key.
    for (bad, want) in [
        (
            text.replacen("law = \"nnpid\"", "law = \"constant\"", 1),
            "key `controller.currents_a`: law = \"constant\" needs the four currents",
        ),
        (
            text.replacen(
                "law = \"nnpid\"",
                "law = \"constant\"\ncurrents_a = [0.5, 1.0, 1.5, 9.0]",
                1,
            ),
            "key `controller.currents_a[3]`: must lie in [0,",
        ),
        (
            text.replacen(
                "law = \"nnpid\"",
                "law = \"nnpid\"\ncurrents_a = [0.5, 1.0, 1.5, 2.0]",
                1,
            ),
            "key `controller.currents_a`: is for law = \"constant\" only",
        ),
    ] {
        std::fs::write(&short, bad).unwrap();
        let o = skyloop(&[
            "simulate",
            short.to_str().unwrap(),
            "--out",
            sim_dir.to_str().unwrap(),
        ]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.code() == Some(2) && e.contains(want), "{e}");
    }
}

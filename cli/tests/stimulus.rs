//! `[[stimulus]]` in whole runs: a steering stimulus equal to the manoeuvre
//! gives the manoeuvre's run; a damper-current override is the current the
//! plant applies (read back from the recording by the Python `mcap` package,
//! a reader that knows nothing of skyloop), recorded on `/stimulus`; and a run
//! with stimuli replays bit for bit. A tunable stimulus rides as the value
//! set in the schedule, replays, and equals `simulate` in lockstep.

mod common;

use common::{schedules, scratch, skyloop, summary};

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// A shipped schedule in a scratch folder, its parameter paths made absolute,
/// with `drop` (a table header such as `[manoeuvre]`, up to the next) left
/// out and `extra` appended.
fn variant(base: &str, name: &str, drop: Option<&str>, extra: &str) -> PathBuf {
    let dir = schedules();
    let mut text = std::fs::read_to_string(dir.join(base))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", dir.display()));
    if let Some(header) = drop {
        let at = text.find(header).unwrap();
        let end = text[at + header.len()..]
            .find("\n[")
            .map_or(text.len(), |e| at + header.len() + e + 1);
        text.replace_range(at..end, "");
    }
    let path = scratch(&format!("schedule_{name}")).join(format!("{name}.toml"));
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
}

fn ok(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}
/// What `script` prints, run by python3 on `file`.
fn python(script: &str, file: &Path) -> String {
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(file)
        .output()
        .unwrap();
    ok(&o);
    String::from_utf8_lossy(&o.stdout).trim().to_string()
}

/// `skyloop replay` of the run in `out` says it equals the run bit for bit.
fn replays_bit_for_bit(out: &Path) {
    let o = skyloop(&["replay", out.to_str().unwrap()]);
    ok(&o);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("equals the run bit for bit"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

/// One column of a run's `trace.csv`.
fn column(dir: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    let at = lines
        .next()
        .unwrap()
        .split(',')
        .position(|h| h == name)
        .unwrap();
    lines
        .map(|l| l.split(',').nth(at).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn a_steering_ramp_stimulus_equal_to_the_step_steer_gives_its_run() {
    // ISO 7401's step steer, written once as the manoeuvre and once as a ramp
    // stimulus on a straight run: the same steering, so the same car. The
    // manoeuvre's time is the plant's sum of steps, the stimulus's the cycle
    // times 1 ms; they differ in the last bits, nowhere else.
    let manoeuvre = variant("step_steer_80kmh.toml", "steer_manoeuvre", None, "");
    let stimulus = variant(
        "step_steer_80kmh.toml",
        "steer_stimulus",
        Some("[manoeuvre]"),
        "[[stimulus]]\nkind = \"ramp\"\ntarget = \"steer\"\nstart_s = 1.0\nto = 0.035\nramp_s = 0.1\n",
    );
    let (a, b) = (scratch("steer_a"), scratch("steer_b"));
    for (s, out) in [(&manoeuvre, &a), (&stimulus, &b)] {
        ok(&skyloop(&[
            "simulate",
            s.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]));
    }
    let (ya, yb) = (column(&a, "yaw_rate_radps"), column(&b, "yaw_rate_radps"));
    assert_eq!(ya.len(), yb.len());
    let peak = ya.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.1, "the step steer turns the bus: {peak} rad/s");
    for (k, (x, y)) in ya.iter().zip(&yb).enumerate() {
        assert!((x - y).abs() <= 1e-9 * peak, "cycle {k}: {x} against {y}");
    }
    let (ra, rb) = (&summary(&a)["ride"], &summary(&b)["ride"]);
    for (key, v) in ra.as_object().unwrap() {
        let (x, y) = (v.as_f64().unwrap(), rb[key].as_f64().unwrap());
        assert!(
            (x - y).abs() <= 1e-9 * x.abs().max(1e-12),
            "{key}: {x} against {y}"
        );
    }
}

/// `/plant/state` (by the protobuf decoder) and `/stimulus` (JSON) of a recording.
fn recorded(mcap: &Path) -> (Vec<Value>, Vec<Value>) {
    let script = r#"
import json, sys
sys.path.insert(0, sys.argv[-1])
from mcap.reader import make_reader
from mcap_rows import rows
for _, topic, r in rows(sys.argv[1], ["/plant/state"]):
    print(json.dumps({"topic": topic, **r}))
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(topics=["/stimulus"]):
        assert channel.message_encoding == "json", channel.message_encoding
        print(json.dumps({"topic": channel.topic, **json.loads(message.data)}))
"#;
    let o = Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg("-c")
        .arg(script)
        .arg(mcap)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests"))
        .output()
        .expect("python3 runs");
    ok(&o);
    let (mut state, mut stim) = (Vec::new(), Vec::new());
    for l in String::from_utf8_lossy(&o.stdout).lines() {
        let v: Value = serde_json::from_str(l).unwrap();
        match v["topic"].as_str() {
            Some("/plant/state") => state.push(v),
            _ => stim.push(v),
        }
    }
    (state, stim)
}

#[test]
fn a_damper_current_override_is_what_the_plant_applies_recorded_and_replayed() {
    // The front-left damper held at 2 A from 0.5 s to 1.5 s, whatever the
    // sky-hook commands: its effective current, a first-order lag at
    // eta = 190 /s, settles on 2 A within the window (e^-190 of the step left
    // after a second) and leaves it after.
    let s = variant(
        "ride_grade_b_80kmh.toml",
        "current_override",
        None,
        "[[stimulus]]\nkind = \"step\"\ntarget = \"current.fl\"\nstart_s = 0.5\nend_s = 1.5\nvalue = 2.0\n\
         [[stimulus]]\nkind = \"sine\"\ntarget = \"road.all\"\namplitude = 0.005\nfrequency_hz = 1.5\n\
         [[stimulus]]\nkind = \"chirp\"\ntarget = \"sensor.roll_rate_radps\"\nmode = \"add\"\nend_s = 2.0\namplitude = 0.01\nf0_hz = 1.0\nf1_hz = 20.0\n\
         [[stimulus]]\nkind = \"table\"\ntarget = \"steer\"\npoints = [[0.0, 0.0], [1.0, 0.01]]\n",
    );
    let out = scratch("current_override");
    ok(&skyloop(&[
        "run",
        s.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--controller",
        "skyhook",
        "--duration-s",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]));
    let (state, stim) = recorded(&out.join("run.mcap"));
    assert_eq!((state.len(), stim.len()), (2000, 2000));
    let eff = |k: usize| state[k]["current_eff_a"][0].as_f64().unwrap();
    assert!((eff(1499) - 2.0).abs() < 1e-9, "{}", eff(1499));
    assert!((eff(1999) - 2.0).abs() > 1e-3, "{}", eff(1999));
    assert!((eff(499) - 2.0).abs() > 1e-3, "{}", eff(499));
    for (k, m) in stim.iter().enumerate() {
        let inside = (500..1500).contains(&k);
        assert_eq!(m["cycle"].as_u64(), Some(k as u64));
        // The other three stimuli are in their windows throughout.
        assert_eq!(
            m["active"].as_u64(),
            Some(0b1110 | inside as u64),
            "cycle {k}"
        );
        if inside {
            assert_eq!(m["current_a"][0].as_f64(), Some(2.0), "cycle {k}");
        }
    }
    // The MDF 4 export carries /stimulus too, read back by asammdf.
    let mf4 = out.join("run.mf4");
    ok(&skyloop(&[
        "export",
        out.to_str().unwrap(),
        "--mdf4",
        mf4.to_str().unwrap(),
    ]));
    let script = "import sys\nfrom asammdf import MDF\nm = MDF(sys.argv[1])\n\
        g = [g.channel_group.acq_name for g in m.groups].index('/stimulus')\n\
        c = m.get('current_fl_a', group=g).samples\n\
        print(len(c), sum(1 for v in c[500:1500] if v == 2.0))\n";
    assert_eq!(python(script, &mf4), "2000 1000");
    // Every stimulus is worked out in the loop without allocating.
    assert_eq!(summary(&out)["timing"]["rt_allocations"]["plant"], 0);
    replays_bit_for_bit(&out);
}

#[test]
fn a_bad_stimulus_stops_the_run_before_it_starts_naming_file_line_and_key() {
    let s = variant(
        "ride_grade_b_80kmh.toml",
        "bad_stimulus",
        None,
        "[[stimulus]]\nkind = \"sine\"\ntarget = \"road.fl\"\namplitude = 0.8\nfrequency_hz = 1.0\n",
    );
    let o = skyloop(&[
        "simulate",
        s.to_str().unwrap(),
        "--out",
        scratch("bad").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("bad_stimulus.toml:") && err.contains("key `stimulus[0].amplitude`"),
        "{err}"
    );
}

/// The ride schedule under the sky-hook law, `duration_s` long, with `extra`
/// appended.
fn skyhook_variant(name: &str, duration_s: f64, extra: &str) -> PathBuf {
    let base = variant("ride_grade_b_80kmh.toml", name, None, extra);
    let text = std::fs::read_to_string(&base)
        .unwrap()
        .replace("duration_s = 40.0", &format!("duration_s = {duration_s:?}"))
        .replace("law = \"nnpid\"", "law = \"skyhook\"");
    std::fs::write(&base, text).unwrap();
    base
}

const SKY_STEP: &str =
    "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nvalue = 3000.0\n";

#[test]
fn a_tunable_step_over_the_whole_run_simulates_as_the_value_in_the_schedule() {
    // The sky-hook coefficient set to 3000 N s/m by a stimulus from cycle 0
    // on, and in the schedule: the same run, bit for bit.
    let driven = skyhook_variant("sky_driven", 5.0, SKY_STEP);
    let set = skyhook_variant(
        "sky_set",
        5.0,
        "[controller.skyhook]\nc_sky_ns_per_m = 3000.0\n",
    );
    let plain = skyhook_variant("sky_plain", 5.0, "");
    let dirs = [scratch("sky_a"), scratch("sky_b"), scratch("sky_c")];
    for (s, out) in [&driven, &set, &plain].into_iter().zip(&dirs) {
        ok(&skyloop(&[
            "simulate",
            s.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]));
    }
    let trace = |d: &Path| std::fs::read_to_string(d.join("trace.csv")).unwrap();
    let (a, b, c) = (summary(&dirs[0]), summary(&dirs[1]), summary(&dirs[2]));
    assert_eq!(a["controller"], "skyhook");
    // serde_json prints the shortest text that reads back as the same f64: equal text, equal bits.
    assert_eq!(a["ride"], b["ride"]);
    assert!(trace(&dirs[0]) == trace(&dirs[1]), "the traces differ");
    assert_ne!(a["ride"], c["ride"], "the coefficient changes the ride");
}

#[test]
fn a_tunable_sweep_in_lockstep_replays_bit_for_bit_equals_simulate_and_is_recorded() {
    // A step of the sky-hook coefficient over 0.5 s to 1.2 s, a 5 Hz sine of
    // it over 1.5 s to 1.8 s, the schedule's 6000 N s/m between and after.
    let sweep = "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nstart_s = 0.5\nend_s = 1.2\nvalue = 3000.0\n\
                 [[stimulus]]\nkind = \"sine\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nstart_cycle = 1500\nend_cycle = 1800\noffset = 5000.0\namplitude = 2000.0\nfrequency_hz = 5.0\n";
    let s = skyhook_variant("sky_sweep", 2.0, sweep);
    let out = scratch("sky_sweep_run");
    ok(&skyloop(&[
        "run",
        s.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--out",
        out.to_str().unwrap(),
    ]));
    let sim = scratch("sky_sweep_sim");
    ok(&skyloop(&[
        "simulate",
        s.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
    ]));
    let plain = skyhook_variant("sky_sweep_plain", 2.0, "");
    let plain_dir = scratch("sky_sweep_plain_sim");
    ok(&skyloop(&[
        "simulate",
        plain.to_str().unwrap(),
        "--out",
        plain_dir.to_str().unwrap(),
    ]));
    let run = summary(&out);
    assert_eq!(run["ride"], summary(&sim)["ride"], "lockstep and simulate");
    assert_ne!(run["ride"], summary(&plain_dir)["ride"], "the sweep rides");
    // Its changes: the step's value and return, 300 values of the sine and its return.
    let controller: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("controller.json")).unwrap())
            .unwrap();
    assert_eq!(controller["tunable_stimulus_changes"], 303);
    assert!(
        controller.get("calibrations").is_none(),
        "a stimulus is no calibration: {}",
        controller["calibrations"]
    );
    assert_eq!(summary(&out)["timing"]["rt_allocations"]["controller"], 0);
    // `/stimulus` carries the value set for each cycle's frame, null outside the windows.
    let (_, stim) = recorded(&out.join("run.mcap"));
    assert_eq!(stim.len(), 2000);
    for (k, m) in stim.iter().enumerate() {
        let v = &m["tunable"][0];
        let t = (k as f64 - 1500.0) * 1e-3;
        match k {
            500..=1199 => assert_eq!(v.as_f64(), Some(3000.0), "cycle {k}"),
            1500..=1799 => {
                let want = 5000.0 + 2000.0 * (std::f64::consts::TAU * 5.0 * t).sin();
                assert!((v.as_f64().unwrap() - want).abs() < 1e-9, "cycle {k}: {v}");
            }
            _ => assert!(v.is_null(), "cycle {k}: {v}"),
        }
        assert!(m["tunable"][1].is_null(), "cycle {k}");
    }
    // The MDF 4 export carries it, read back by asammdf.
    let mf4 = out.join("run.mf4");
    ok(&skyloop(&[
        "export",
        out.to_str().unwrap(),
        "--mdf4",
        mf4.to_str().unwrap(),
    ]));
    let script = "import sys, math\nfrom asammdf import MDF\nm = MDF(sys.argv[1])\n\
        g = [g.channel_group.acq_name for g in m.groups].index('/stimulus')\n\
        c = m.get('tunable.skyhook.c_sky_ns_per_m', group=g)\n\
        assert c.unit == 'N s/m', c.unit\n\
        c = c.samples\n\
        print(len(c), sum(1 for v in c[500:1200] if v == 3000.0), sum(1 for v in c if math.isnan(v)))\n";
    assert_eq!(python(script, &mf4), "2000 700 1000");
    replays_bit_for_bit(&out);
}

#[test]
fn a_tunable_step_in_real_time_replays_bit_for_bit() {
    // Whatever the wall clock did to the activations, the controller set the
    // coefficient before the frames the window names, and back after it.
    let s = skyhook_variant(
        "sky_realtime",
        1.0,
        "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nstart_cycle = 300\nend_cycle = 700\nvalue = 2000.0\n",
    );
    let out = scratch("sky_realtime_run");
    ok(&skyloop(&[
        "run",
        s.to_str().unwrap(),
        "--mode",
        "realtime",
        "--out",
        out.to_str().unwrap(),
    ]));
    let controller: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("controller.json")).unwrap())
            .unwrap();
    assert_eq!(controller["tunable_stimulus_changes"], 2);
    assert_eq!(summary(&out)["timing"]["rt_allocations"]["controller"], 0);
    replays_bit_for_bit(&out);
}

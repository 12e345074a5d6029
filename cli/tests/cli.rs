//! The `skyloop` command line as a user scripts it: exact CSV headers, one row per
//! millisecond, and one clear error with a non-zero exit for bad input.

mod common;

use common::{scratch_path, skyloop};

use std::path::{Path, PathBuf};
use std::process::Output;

fn params(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../plant/params")
        .join(name)
        .display()
        .to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn damper_bench_writes_one_row_per_ms() {
    let csv = scratch_path("bench.csv");
    let o = skyloop(&[
        "damper-bench",
        "--params",
        &params("mr_damper_paper_table1.toml"),
        "--current-a",
        "1.0",
        "--amplitude-m",
        "0.03",
        "--frequency-hz",
        "0.3",
        "--cycles",
        "2",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t_s,x_m,v_mps,force_n"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    // Two cycles at 0.3 Hz: 6.667 s, rows at 0, 1, ..., 6666 ms.
    assert_eq!(rows.len(), 6667);
    for (k, r) in rows.iter().enumerate() {
        assert!((r[0] - k as f64 * 1e-3).abs() < 1e-9);
        let w = 2.0 * std::f64::consts::PI * 0.3;
        assert!((r[1] - 0.03 * (w * r[0]).sin()).abs() < 1e-8);
        assert!((r[2] - 0.03 * w * (w * r[0]).cos()).abs() < 1e-8);
        assert!(r[3].is_finite());
    }
    // Starts from rest: z = y = 0, so the first force is viscous only, far below yield.
    assert!(
        rows[0][3].abs() < 300.0 && rows[500][3] > 800.0,
        "{:?} {:?}",
        rows[0],
        rows[500]
    );
}

#[test]
fn damper_bench_draws_png_and_svg() {
    for ext in ["png", "svg"] {
        let out = scratch_path(&format!("loops.{ext}"));
        let o = skyloop(&[
            "damper-bench",
            "--params",
            &params("mr_damper_spencer1997.toml"),
            "--plot",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let bytes = std::fs::read(&out).unwrap();
        if ext == "png" {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        } else {
            let svg = String::from_utf8(bytes).unwrap();
            assert!(svg.contains("<svg") && svg.contains("2.0 A") && svg.contains("force (N)"));
        }
    }
}

#[test]
fn road_writes_four_tracks() {
    let csv = scratch_path("road.csv");
    let o = skyloop(&[
        "road",
        "--class",
        "B",
        "--speed-kmh",
        "80",
        "--duration-s",
        "2",
        "--seed",
        "4",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t_s,q_fl_m,q_fr_m,q_rl_m,q_rr_m"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2001);
    // The rear follows the front one wheelbase (3.3 m) later: 148.5 ms at 80 km/h.
    let delay: f64 = 3.3 / (80.0 / 3.6);
    let k = 1000;
    let later = k + (delay * 1e3) as usize;
    let frac = delay * 1e3 - (delay * 1e3).floor();
    let rear = rows[later][3] + frac * (rows[later + 1][3] - rows[later][3]);
    assert!(
        (rear - rows[k][1]).abs() < 2e-4,
        "rear {rear} vs front {}",
        rows[k][1]
    );
    // Same seed, same road.
    let again = scratch_path("road2.csv");
    skyloop(&[
        "road",
        "--class",
        "B",
        "--speed-kmh",
        "80",
        "--duration-s",
        "2",
        "--seed",
        "4",
        "--csv",
        again.to_str().unwrap(),
    ]);
    assert_eq!(text, std::fs::read_to_string(&again).unwrap());
}

#[test]
fn bad_parameter_file_names_file_and_key() {
    let bad = scratch_path("bad_damper.toml");
    let text = std::fs::read_to_string(params("mr_damper_paper_table1.toml")).unwrap();
    std::fs::write(
        &bad,
        text.replace("current_max_a = 2.0", "current_max_a = -1.0"),
    )
    .unwrap();
    let csv = scratch_path("never.csv");
    let o = skyloop(&[
        "damper-bench",
        "--params",
        bad.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("bad_damper.toml:")
            && e.contains(": key `current_max_a`: must lie in [0.01, 20], got -1"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "one clear error: {e}");
}

#[test]
fn bad_arguments_are_refused() {
    let csv = scratch_path("x.csv");
    let csv = csv.to_str().unwrap();
    let table1 = params("mr_damper_paper_table1.toml");
    let ride = schedule("ride_grade_b_80kmh.toml");
    let cases: [(&[&str], &str); 15] = [
        (
            &[
                "road",
                "--class",
                "Z",
                "--speed-kmh",
                "80",
                "--duration-s",
                "1",
                "--csv",
                csv,
            ],
            "--class",
        ),
        (
            &[
                "road",
                "--class",
                "B",
                "--speed-kmh",
                "-80",
                "--duration-s",
                "1",
                "--csv",
                csv,
            ],
            "--speed-kmh",
        ),
        (
            &[
                "road",
                "--class",
                "B",
                "--speed-kmh",
                "80",
                "--duration-s",
                "NaN",
                "--csv",
                csv,
            ],
            "--duration-s",
        ),
        (
            &[
                "damper-bench",
                "--params",
                "/nonexistent.toml",
                "--csv",
                csv,
            ],
            "/nonexistent.toml",
        ),
        (
            &[
                "damper-bench",
                "--params",
                &table1,
                "--current-a",
                "3",
                "--csv",
                csv,
            ],
            "--current-a",
        ),
        // Numbers that made commands run without end or panic: refused in one line.
        (
            &[
                "road",
                "--class",
                "B",
                "--speed-kmh",
                "80",
                "--duration-s",
                "1e308",
                "--csv",
                csv,
            ],
            "--duration-s: must lie in [0.001, 3600]",
        ),
        (
            &[
                "road",
                "--class",
                "B",
                "--speed-kmh",
                "1e308",
                "--duration-s",
                "1",
                "--csv",
                csv,
            ],
            "--speed-kmh: must lie in [0.1, 216]",
        ),
        (
            &[
                "damper-bench",
                "--params",
                &table1,
                "--cycles",
                "1e300",
                "--csv",
                csv,
            ],
            "--cycles: must lie in [0.01, 1000]",
        ),
        (
            &[
                "damper-bench",
                "--params",
                &table1,
                "--frequency-hz",
                "1e-6",
                "--plot",
                csv,
            ],
            "--frequency-hz: must lie in [0.01, 100]",
        ),
        (&["bench", "--wake-cycles", "0"], "--wake-cycles"),
        (
            &[
                "train",
                "schedules/ride_grade_b_80kmh.toml",
                "--epochs",
                "0",
            ],
            "--epochs",
        ),
        (
            &[
                "simulate",
                &schedule("ride_grade_b_80kmh.toml"),
                "--out",
                "/proc/no/such/dir",
            ],
            "/proc/no/such/dir: cannot create",
        ),
        // Flags that name a kind are parsed as that kind, before anything runs.
        (
            &["simulate", &ride, "--controller", "pid"],
            "use passive, skyhook, nnpid, constant, fmu or external",
        ),
        (
            &["run", &ride, "--controller", "sky"],
            "use passive, skyhook, nnpid, constant, fmu or external",
        ),
        (
            &["run", &ride, "--record", "all"],
            "use full, preview or off",
        ),
    ];
    for (args, names) in cases {
        let o = skyloop(args);
        assert_eq!(o.status.code(), Some(2), "{args:?} should fail with exit 2");
        assert!(stderr(&o).contains(names), "{args:?}: {}", stderr(&o));
    }
    let o = skyloop(&["road", "--class", "B"]);
    assert!(!o.status.success() && stderr(&o).contains("--speed-kmh"));
}

fn schedule(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../schedules")
        .join(name)
        .display()
        .to_string()
}

#[test]
fn simulate_writes_a_summary_and_repeats_bit_for_bit() {
    let mut texts = Vec::new();
    for run in 0..2 {
        let out = scratch_path(&format!("sim{run}"));
        let o = skyloop(&[
            "simulate",
            &schedule("snaking_50kmh.toml"),
            "--controller",
            "nnpid",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        texts.push(std::fs::read_to_string(out.join("summary.json")).unwrap());
    }
    assert_eq!(texts[0], texts[1], "same seed, same summary");
    let s = &texts[0];
    for key in [
        "\"schedule\"",
        "\"mode\": \"simulate\"",
        "\"controller\": \"nnpid\"",
        "\"duration_s\": 25.0",
        "\"cycles\": 25000",
        "\"body_accel_wk_rms_mps2\"",
        "\"body_accel_rms_mps2\"",
        "\"pitch_accel_rms_radps2\"",
        "\"roll_accel_rms_radps2\"",
        "\"roll_angle_peak_rad\"",
        "\"yaw_rate_peak_radps\"",
        "\"tire_load_rms_n\"",
        "\"suspension_travel_max_m\"",
    ] {
        assert!(s.contains(key), "summary lacks {key}: {s}");
    }
}

#[test]
fn compare_writes_a_table_and_plots() {
    let out = scratch_path("cmp");
    let o = skyloop(&[
        "compare",
        &schedule("snaking_50kmh.toml"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("passive")
            && table.contains("skyhook")
            && table.contains("nnpid")
            && table.contains('%'),
        "{table}"
    );
    for f in [
        "psd.png",
        "roll_yaw.png",
        "compare.json",
        "passive/summary.json",
        "nnpid/summary.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
}

/// A variant of a shipped schedule in a scratch folder, its parameter paths
/// made absolute so they resolve from there.
fn variant_text(text: &str, name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules");
    let path = scratch_path(name);
    std::fs::write(
        &path,
        text.replace("\"../", &format!("\"{}/../", dir.display())),
    )
    .unwrap();
    path
}

#[test]
fn bad_schedule_names_file_line_and_key() {
    let text = std::fs::read_to_string(schedule("ride_grade_b_80kmh.toml")).unwrap();
    let task = |extra: &str| format!("{text}\n[[realtime.task]]\nname = \"controller\"\n{extra}\n");
    let cases = [
        (text.replace("speed_kmh = 80.0", "speed_kmh = -80.0"), "speed_kmh", "key `road.speed_kmh`: must lie in [0, 216], got -80"),
        (text.replace("class = \"B\"", "class = \"Q\""), "class", "key `road.class`: unknown variant `Q`"),
        (text.replace("kind = \"iso8608\"", "kind = \"iso8068\""), "kind = \"iso8068", "key `road.kind`: unknown variant `iso8068`, expected one of"),
        (text.replace("duration_s = 40.0", "duration_s = 40.0\ndurations = 3"), "durations", "unknown field `durations`"),
        (text.replace("law = \"nnpid\"", "law = \"fuzzy\""), "law = \"fuzzy", "key `controller.law`: unknown variant `fuzzy`"),
        (task("period_us = 1000\npriority = 120"), "priority = 120", "key `realtime.task[0].priority`: must lie in [1, 99], got 120"),
        (task("period_us = 4611686018427387904"), "period_us = 46", "key `realtime.task[0].period_us`: must lie in [1000, 1000000], got 4611686018427387904"),
        (task("period_us = 18446744073710000"), "period_us = 18", "key `realtime.task[0].period_us`: must lie in [1000, 1000000]"),
        (task("period_us = 2000\ncpu = 1024"), "cpu = 1024", "key `realtime.task[0].cpu`: this machine has CPUs 0 to"),
        (task("period_us = 2000\nphase_us = 2000"), "phase_us", "key `realtime.task[0].phase_us`: must lie in [0, 1999], got 2000"),
        (format!("{text}\n[[expect]]\nmetric = \"timing.wake_latncy_us.p99\"\nmax = 50\n"), "metric = \"timing.wake_latncy", "key `expect[0].metric`: `timing.wake_latncy_us.p99` is no figure of a run's summary"),
        (format!("{text}\n[realtime]\ncommand_timeout_cycles = 0\n"), "command_timeout_cycles", "key `realtime.command_timeout_cycles`: must lie in [1, 10000], got 0"),
        (format!("{text}\n[[inject]]\nkind = \"delay\"\ntask = \"plant\"\nextra_us = 500\nfrom_cycle = 10\nto_cycle = 5\n"), "to_cycle", "key `inject[0].to_cycle`: must lie in [from_cycle, 3600000], got 5"),
    ];
    for (k, (bad, line_has, want)) in cases.iter().enumerate() {
        let path = variant_text(bad, &format!("bad_{k}.toml"));
        let o = skyloop(&[
            "simulate",
            path.to_str().unwrap(),
            "--out",
            scratch_path("never").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "case {k}");
        let e = stderr(&o);
        assert!(
            e.contains(&format!("bad_{k}.toml")) && e.contains(want),
            "case {k}: {e}"
        );
        assert_eq!(e.trim_end().lines().count(), 1, "one line: {e}");
        let line = bad
            .lines()
            .enumerate()
            .filter(|(_, l)| l.contains(line_has))
            .map(|(n, _)| n + 1)
            .last()
            .unwrap();
        assert!(
            e.contains(&format!(".toml:{line}: key")),
            "case {k}, line {line}: {e}"
        );
    }
}

#[test]
fn overrides_and_run_options_reach_the_nodes_through_the_resolved_schedule() {
    let out = scratch_path("resolved");
    let o = skyloop(&[
        "run",
        &schedule("snaking_50kmh.toml"),
        "--mode",
        "lockstep",
        "--duration-s",
        "0.5",
        "--set",
        "controller.law=skyhook",
        "--set",
        "controller.skyhook.c_sky_ns_per_m=4000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let resolved = std::fs::read_to_string(out.join("schedule.resolved.toml")).unwrap();
    assert!(
        resolved.contains("law = \"skyhook\"") && resolved.contains("c_sky_ns_per_m = 4000"),
        "{resolved}"
    );
    assert!(
        resolved.contains("mode = \"lockstep\"") && resolved.contains("duration_s = 0.5"),
        "{resolved}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["controller"], "skyhook");
    assert_eq!(summary["cycles"], 500);
    let bad = skyloop(&[
        "run",
        &schedule("snaking_50kmh.toml"),
        "--set",
        "controller.lawz=skyhook",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        stderr(&bad).contains("controller.lawz") && stderr(&bad).contains("unknown field `lawz`"),
        "{}",
        stderr(&bad)
    );
}

/// The example DCU's schedule and DBC copied to a scratch folder, the DBC
/// changed by `dbc` and the schedule by `schedule` (each a list of replacements).
fn ecu_variant(name: &str, dbc: &[(&str, &str)], schedule: &[(&str, &str)]) -> PathBuf {
    let src = common::repo().join("examples/damper-ecu");
    let dir = common::scratch(name);
    let mut d = std::fs::read_to_string(src.join("damper_ecu.dbc")).unwrap();
    for (a, b) in dbc {
        assert!(d.contains(a), "{a}");
        d = d.replace(a, b);
    }
    std::fs::write(dir.join("damper_ecu.dbc"), d).unwrap();
    let mut s = std::fs::read_to_string(src.join("damper_ecu.toml"))
        .unwrap()
        .replace("\"../../", &format!("\"{}/../../", src.display()));
    for (a, b) in schedule {
        assert!(s.contains(a), "{a}");
        s = s.replace(a, b);
    }
    let path = dir.join("damper_ecu.toml");
    std::fs::write(&path, s).unwrap();
    path
}

#[test]
fn skyloop_bus_prints_both_plans_and_names_each_mistake_by_file_line_and_key() {
    let ecu = common::repo().join("examples/damper-ecu/damper_ecu.toml");
    let o = skyloop(&["bus", ecu.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan = String::from_utf8_lossy(&o.stdout).into_owned();
    for line in [
        "BodyAcc               0x120 bench       10 ms",
        "VehicleSpeed          0x130 bench       20 ms",
        "DamperCmd             0x200 ECU         10 ms",
        "VehSpeed                 <- speed_mps (in km/h, x3.6)",
        "IgnitionOn               = 1  (schedule)",
        "the ECU answers BodyAcc with DamperCmd",
    ] {
        assert!(plan.contains(line), "{line}\n{plan}");
    }
    let ride = common::schedules().join("ride_grade_b_80kmh.toml");
    let o = skyloop(&["bus", ride.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let own = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        own.contains("SKY_Sensor1           0x101 bench        1 ms"),
        "{own}"
    );
    assert!(
        own.contains("CurrentFl                -> current_fl_a"),
        "{own}"
    );
    // Each mistake: the schedule's file, line and key, and the DBC's line.
    type Edits<'a> = &'a [(&'a str, &'a str)];
    let cases: [(&str, Edits, Edits, &str); 4] = [
        (
            "unknown unit",
            &[("\"deg/s\"", "\"furlong/s\"")],
            &[],
            ":46: key `can.map.\"BodyRates.RollRate\"`: ",
        ),
        (
            "no such signal",
            &[],
            &[("\"BodyAcc.AccZ_RR\"", "\"BodyAcc.AccZ_XX\"")],
            "key `can.map.\"BodyAcc.AccZ_XX\"`: ",
        ),
        (
            "no period",
            &[("BA_ \"GenMsgCycleTime\" BO_ 320 100;\n", "")],
            &[],
            "key `can.period_ms.Ignition`: ",
        ),
        (
            "overlap",
            &[],
            &[(
                "\"Ignition.IgnitionOn\" = 1",
                "\"VehicleSpeed.VehSpeed\" = 50",
            )],
            "key `can.signals.\"VehicleSpeed.VehSpeed\"`: ",
        ),
    ];
    for (what, dbc, schedule, key) in cases {
        let path = ecu_variant(&format!("bus_{}", what.replace(' ', "_")), dbc, schedule);
        let o = skyloop(&["bus", path.to_str().unwrap()]);
        let e = stderr(&o);
        assert!(!o.status.success(), "{what}: {e}");
        assert!(
            e.contains(&format!("{}", path.display())) && e.contains(key),
            "{what}: {e}"
        );
        if what == "unknown unit" {
            assert!(
                e.contains("damper_ecu.dbc:26: signal `BodyRates.RollRate`"),
                "{e}"
            );
        }
        eprintln!("{what}: {e}");
    }
    // A draft from the DBC alone maps what units and names suggest.
    let dbc = common::repo().join("examples/damper-ecu/damper_ecu.dbc");
    let o = skyloop(&["bus", "--draft", dbc.to_str().unwrap(), "--ecu", "DCU"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let draft = String::from_utf8_lossy(&o.stdout).into_owned();
    for line in [
        "\"BodyAcc.AccZ_FL\" = \"accel_fl_mps2\"",
        "\"SuspDefl.Defl_RR\" = \"deflection_rr_m\"",
        "\"BodyRates.RollRate\" = \"roll_rate_radps\"",
        "\"VehicleSpeed.VehSpeed\" = \"speed_mps\"",
        "\"DamperCmd.I_FR\" = \"current_fr_a\"",
        "\"Ignition.IgnitionOn\" = 0",
    ] {
        assert!(draft.contains(line), "{line}\n{draft}");
    }
}

#[test]
fn training_on_a_suite_scores_its_held_out_cases_never_trains_on_them_and_repeats_bit_for_bit() {
    let dir = scratch_path("train-suite");
    std::fs::create_dir_all(&dir).unwrap();
    let suite = dir.join("suite.toml");
    std::fs::write(
        &suite,
        format!(
            r#"name = "grid"
[[case]]
name = "ride"
schedule = "{ride}"
mode = "simulate"
duration_s = 1.0
set = {{ "controller.law" = "nnpid" }}
[case.sweep]
"road.seed" = {{ range = [1, 3] }}

[[case]]
name = "ride_passive"
schedule = "{ride}"
mode = "simulate"
duration_s = 1.0
set = {{ "controller.law" = "passive" }}

[[case]]
name = "snaking"
schedule = "{snaking}"
mode = "simulate"
duration_s = 1.0
held_out = true
"#,
            ride = schedule("ride_grade_b_80kmh.toml"),
            snaking = schedule("snaking_50kmh.toml"),
        ),
    )
    .unwrap();
    let train = |seed: &str, out: &str| {
        let out = dir.join(out);
        let o = skyloop(&[
            "train",
            suite.to_str().unwrap(),
            "--epochs",
            "2",
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        (std::fs::read_to_string(out).unwrap(), stderr(&o))
    };
    let (a, said) = train("5", "a.json");
    let (b, _) = train("5", "b.json");
    let (c, _) = train("6", "c.json");
    assert_eq!(a, b, "the same seed gives the same weights");
    assert_ne!(a, c, "another seed draws other roads");
    // One cell of three seeds trains; the passive case is no NN-PID; the held-out case only scores.
    assert!(said.contains("1 schedules, 1 held out"), "{said}");
    assert_eq!(said.matches("held-out mean Wk").count(), 3, "{said}");
    let w: serde_json::Value = serde_json::from_str(&a).unwrap();
    assert_eq!(w["trained_on"], serde_json::json!(["grid/ride.seed=1"]));
    assert_eq!(w["version"], 2);
    // The condition inputs' weights moved from the shipped file's zeros.
    let rows = w["w_hidden"].as_array().unwrap();
    assert!(rows.iter().all(|r| r.as_array().unwrap().len() == 10));
    assert!(rows.iter().any(|r| r.as_array().unwrap()[6..]
        .iter()
        .any(|x| x.as_f64() != Some(0.0))));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_envelope_loads_whole_with_its_six_laws() {
    // 4 manoeuvres x 4 speeds x 3 classes x 2 loads x 6 laws x 20 seeds, each
    // case checked at load; under the suite's limit of cases.
    let suite = common::schedules().join("envelope/suite.toml");
    let o = skyloop(&["test", suite.to_str().unwrap(), "--list"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let list = String::from_utf8_lossy(&o.stdout);
    assert_eq!(list.lines().count(), 4 * 4 * 3 * 2 * 6 * 20);
    for law in ["passive", "skyhook", "nnpid", "skyhook_on_off"] {
        let n = list
            .lines()
            .filter(|l| l.contains(&format!(".controller={law}.")))
            .count();
        assert_eq!(n, 4 * 4 * 3 * 2 * 20, "{law}");
    }
}

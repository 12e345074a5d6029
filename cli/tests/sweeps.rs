//! Sweeps and clusters: cases listed by a stable index, run one by one as a
//! cluster's array tasks would (`--index env`), merged by `skyloop report`
//! into what one `skyloop test` run gives, a missing case named, and the
//! statistics over seeds checked against a computation by hand.

mod common;

use common::scratch;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn skyloop(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_skyloop"));
    c.args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("skyloop runs")
}

/// Six short simulate cases: two laws on three road seeds.
fn suite(dir: &Path) -> PathBuf {
    let schedules = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules");
    let path = dir.join("sweep.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"sweep\"\n[[case]]\nname = \"ride\"\nschedule = {:?}\nmode = \"simulate\"\nduration_s = 2.0\n[case.sweep]\n\"controller.law\" = [\"passive\", \"skyhook\"]\n\"road.seed\" = {{ range = [1, 3] }}\n",
            schedules.join("ride_grade_b_80kmh.toml").display().to_string()
        ),
    )
    .unwrap();
    path
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn cases_are_listed_by_a_stable_index_and_a_bad_index_is_refused_with_the_count() {
    let dir = scratch("list");
    let s = suite(&dir);
    let list = skyloop(&["test", s.to_str().unwrap(), "--list"], &[]);
    assert!(list.status.success(), "{}", text(&list));
    let lines: Vec<String> = String::from_utf8_lossy(&list.stdout)
        .lines()
        .map(str::to_string)
        .collect();
    assert_eq!(lines.len(), 6);
    assert_eq!(lines[0], "0\tsweep/ride.law=passive.seed=1\tsimulate");
    assert_eq!(lines[5], "5\tsweep/ride.law=skyhook.seed=3\tsimulate");
    assert_eq!(
        String::from_utf8_lossy(&skyloop(&["test", s.to_str().unwrap(), "--list"], &[]).stdout),
        String::from_utf8_lossy(&list.stdout)
    );
    let past = skyloop(
        &[
            "test",
            s.to_str().unwrap(),
            "--index",
            "6",
            "--out",
            dir.join("o").to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(past.status.code(), Some(2));
    assert!(
        text(&past).contains("index 6 is past the last case: the suites have 6 cases, 0 to 5"),
        "{}",
        text(&past)
    );
    let unset = skyloop(
        &[
            "test",
            s.to_str().unwrap(),
            "--index",
            "env",
            "--out",
            dir.join("o").to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(unset.status.code(), Some(2));
    assert!(
        text(&unset).contains("SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX"),
        "{}",
        text(&unset)
    );
    let bad = skyloop(
        &[
            "test",
            s.to_str().unwrap(),
            "--index",
            "env",
            "--out",
            dir.join("o").to_str().unwrap(),
        ],
        &[("SLURM_ARRAY_TASK_ID", "x1")],
    );
    assert!(
        bad.status.code() == Some(2)
            && text(&bad).contains("SLURM_ARRAY_TASK_ID: `x1` is not a case index"),
        "{}",
        text(&bad)
    );
}

fn junit_cases(path: &Path) -> Vec<(String, bool)> {
    let xml = std::fs::read_to_string(path).unwrap();
    let mut out = Vec::new();
    for part in xml.split("<testcase ").skip(1) {
        let name = part
            .split("name=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .to_string();
        let head = part.split("</testcase>").next().unwrap();
        out.push((name, !head.contains("<failure")));
    }
    out
}

#[test]
fn cases_run_by_index_merge_into_the_whole_run_and_a_missing_one_is_named() {
    let dir = scratch("merge");
    let s = suite(&dir);
    let (whole, parts) = (dir.join("whole"), dir.join("parts"));
    let o = skyloop(
        &[
            "test",
            s.to_str().unwrap(),
            "--jobs",
            "2",
            "--out",
            whole.to_str().unwrap(),
            "--junit",
            dir.join("whole.xml").to_str().unwrap(),
        ],
        &[],
    );
    assert!(o.status.success(), "{}", text(&o));
    // Every task but one, told its index as a Kubernetes Indexed Job tells it.
    for i in [0, 1, 2, 3, 5] {
        let o = skyloop(
            &[
                "test",
                s.to_str().unwrap(),
                "--index",
                "env",
                "--out",
                parts.to_str().unwrap(),
            ],
            &[("JOB_COMPLETION_INDEX", &i.to_string())],
        );
        assert!(o.status.success(), "{i}: {}", text(&o));
    }
    let missing = skyloop(
        &[
            "report",
            parts.to_str().unwrap(),
            "--junit",
            dir.join("parts.xml").to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(missing.status.code(), Some(1), "{}", text(&missing));
    assert!(
        text(&missing).contains("case 4 (sweep/ride.law=skyhook.seed=2) left no verdicts"),
        "{}",
        text(&missing)
    );
    assert!(
        text(&missing).contains("verdicts: 5 passed, 1 failed"),
        "{}",
        text(&missing)
    );
    let o = skyloop(
        &[
            "test",
            s.to_str().unwrap(),
            "--index",
            "4",
            "--out",
            parts.to_str().unwrap(),
        ],
        &[],
    );
    assert!(o.status.success(), "{}", text(&o));
    let merged = skyloop(
        &[
            "report",
            parts.to_str().unwrap(),
            "--junit",
            dir.join("parts.xml").to_str().unwrap(),
            "--report",
            dir.join("report").to_str().unwrap(),
        ],
        &[],
    );
    assert!(merged.status.success(), "{}", text(&merged));
    assert!(text(&merged).contains("verdicts: 6 passed, 0 failed"));
    assert_eq!(
        junit_cases(&dir.join("parts.xml")),
        junit_cases(&dir.join("whole.xml"))
    );
    // The same figures, bit for bit: every case is deterministic wherever it runs.
    for (name, _) in junit_cases(&dir.join("whole.xml")) {
        let read = |root: &Path| -> Value {
            serde_json::from_str(
                &std::fs::read_to_string(root.join("sweep").join(&name).join("summary.json"))
                    .unwrap(),
            )
            .unwrap()
        };
        assert_eq!(read(&whole)["ride"], read(&parts)["ride"], "{name}");
    }
    // The statistics: recomputed here from the summaries, with t(0.975, 2) = 4.303 from the table.
    let stats: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report/stats.json")).unwrap())
            .unwrap();
    let skyhook = stats
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["label"] == "law=skyhook")
        .expect("a sky-hook group");
    let wk = skyhook["figures"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["metric"] == "ride.body_accel_wk_rms_mps2")
        .unwrap();
    let read = |law: &str, seed: u32| -> f64 {
        let v: Value = serde_json::from_str(
            &std::fs::read_to_string(
                parts.join(format!("sweep/ride.law={law}.seed={seed}/summary.json")),
            )
            .unwrap(),
        )
        .unwrap();
        v["ride"]["body_accel_wk_rms_mps2"].as_f64().unwrap()
    };
    let x: Vec<f64> = (1..=3).map(|s| read("skyhook", s)).collect();
    let mean = x.iter().sum::<f64>() / 3.0;
    let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
    let half = 4.303 * sd / 3f64.sqrt();
    let got = |k: &str| wk["value"][k].as_f64().unwrap();
    assert!(
        (got("mean") - mean).abs() < 1e-12 && (got("sd") - sd).abs() < 1e-12,
        "{wk}"
    );
    assert!((got("high") - mean - half).abs() < 1e-3 * half, "{wk}");
    let change: Vec<f64> = (1..=3)
        .map(|s| read("skyhook", s) / read("passive", s) - 1.0)
        .collect();
    let mean_change = change.iter().sum::<f64>() / 3.0;
    assert!(
        (wk["change_vs_passive"]["mean"].as_f64().unwrap() - mean_change).abs() < 1e-12,
        "{wk}"
    );
    assert!(
        mean_change < -0.05,
        "sky-hook rides better than passive on every seed: {change:?}"
    );
    assert!(text(&merged).contains("statistics sweep/ride law=skyhook over 3 seeds"));
}

//! `skyloop test`: the shipped regression suite judged end to end, its JUnit
//! read back by a third-party parser (Python's junitparser), its HTML report
//! checked for missing pictures and broken links and rendered by headless
//! Chromium, as a person would open it.

mod common;

use common::{repo, scratch, skyloop, skyloop_command};

use std::path::PathBuf;
use std::process::Command;
use std::sync::Mutex;

use serde_json::Value;

/// The regression suite has realtime cases, which measure the machine: no
/// other test's runs beside them.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Every `src="..."` and `href="..."` of an HTML page.
fn links(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for part in html.split(attr).skip(1) {
            out.push(part.split('"').next().unwrap_or("").to_string());
        }
    }
    out
}

/// Each regression planted behind `SKYLOOP_TEST_REGRESSION` (what a bug in
/// skyloop's own pacing, link or slot would do) fails the realtime cases,
/// each by the expectation built to catch it; without it they pass (the
/// test below). This machine may be loaded: the bounds are made for that.
#[test]
fn each_planted_regression_fails_the_realtime_cases_by_the_expectation_built_for_it() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("planted");
    let mut args = vec![
        "test".to_string(),
        repo().join("schedules/regression").display().to_string(),
    ];
    for case in [
        "ride_passive",
        "ride_skyhook",
        "ride_nnpid",
        "snaking_passive",
        "snaking_nnpid",
        "bump_skyhook",
        "pothole_nnpid",
        "stuck_accelerometer",
        "dropped_accelerometer",
        "built_to_fail",
    ] {
        args.extend(["--skip".to_string(), case.to_string()]);
    }
    for (planted, caught) in [
        ("controller_sleep", "timing.unexplained_us.p99"),
        ("late_publish", "timing.unexplained_us.p99"),
        ("drop_command", "timing.misses_by_cause.unexplained"),
    ] {
        let out = dir.join(planted);
        let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
        a.extend(["--out", out.to_str().unwrap()]);
        let o = skyloop_command(&a)
            .env("SKYLOOP_TEST_REGRESSION", planted)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(1), "{planted}: {stdout}");
        for case in ["controller_delay", "controller_killed", "realtime_nnpid"] {
            let v: Value = serde_json::from_str(
                &std::fs::read_to_string(out.join(format!("regression/{case}/verdicts.json")))
                    .unwrap(),
            )
            .unwrap();
            let failed: Vec<&str> = v
                .as_array()
                .or_else(|| v["verdicts"].as_array())
                .unwrap()
                .iter()
                .filter(|x| x["pass"] == false)
                .filter_map(|x| x["metric"].as_str())
                .collect();
            // Every miss has its cause, and the causes add up to the total.
            let s: Value = serde_json::from_str(
                &std::fs::read_to_string(out.join(format!("regression/{case}/summary.json")))
                    .unwrap(),
            )
            .unwrap();
            let causes = s["timing"]["misses_by_cause"].as_object().unwrap();
            assert_eq!(causes.len(), 7, "{planted}: {case}: {causes:?}");
            assert_eq!(
                causes.values().map(|n| n.as_u64().unwrap()).sum::<u64>(),
                s["timing"]["deadline_misses"].as_u64().unwrap(),
                "{planted}: {case}: {causes:?}"
            );
            assert!(
                failed.contains(&caught),
                "{planted}: {case} should fail {caught}, failed {failed:?}\n{stdout}"
            );
        }
    }
}

#[test]
fn the_regression_suite_fails_only_where_it_is_built_to_and_reports_it() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("suite");
    let (junit, report, out) = (dir.join("junit.xml"), dir.join("report"), dir.join("runs"));
    let o = skyloop(&[
        "test",
        repo().join("schedules/regression").to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let fails: Vec<&str> = stdout.lines().filter(|l| l.starts_with("FAIL ")).collect();
    assert_eq!(fails.len(), 1, "{stdout}");
    assert!(
        fails[0].starts_with("FAIL regression/built_to_fail "),
        "{stdout}"
    );
    assert!(
        stdout.trim_end().ends_with("verdicts: 12 passed, 1 failed"),
        "{stdout}"
    );

    // The JUnit file as a CI server reads it.
    let py = Command::new("python3")
        .arg("-c")
        .arg(
            "import sys\nfrom junitparser import JUnitXml, Failure\nxml = JUnitXml.fromfile(sys.argv[1])\n\
             for suite in xml:\n  for case in suite:\n    failed = [r for r in case.result if isinstance(r, Failure)]\n\
             \x20   print(case.name, len(failed), failed[0].message if failed else '')\n",
        )
        .arg(&junit)
        .output()
        .expect("python3");
    assert!(
        py.status.success(),
        "junitparser: {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let rows = String::from_utf8_lossy(&py.stdout);
    let cases: Vec<&str> = rows.lines().collect();
    assert_eq!(cases.len(), 13, "{rows}");
    let failed: Vec<&&str> = cases
        .iter()
        .filter(|l| l.split(' ').nth(1) != Some("0"))
        .collect();
    assert_eq!(failed.len(), 1, "{rows}");
    assert!(
        failed[0].starts_with("built_to_fail 1 ")
            && failed[0].contains("ride.body_accel_wk_rms_mps2"),
        "{rows}"
    );

    // A realtime case measured the machine's floor the same minute, and its
    // summary holds every figure an expectation may name (CAN ones aside).
    let s: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("regression/realtime_nnpid/summary.json")).unwrap(),
    )
    .unwrap();
    assert!(
        s["floor"]["wake_latency_us"]["count"].as_u64().unwrap() >= 900,
        "{}",
        s["floor"]
    );
    for path in skyloop_schedule::expect::metric_paths()
        .iter()
        .filter(|p| !p.starts_with("can."))
    {
        assert!(
            skyloop_suite::verdict::figure(&s, path).is_some(),
            "{path} missing from a realtime summary"
        );
    }

    // The report: every picture and link present, then rendered as a person sees it.
    let index = std::fs::read_to_string(report.join("index.html")).unwrap();
    let pages: Vec<String> = links(&index)
        .into_iter()
        .filter(|l| l.ends_with(".html"))
        .collect();
    assert_eq!(pages.len(), 13, "one page per case");
    for page in &pages {
        let html = std::fs::read_to_string(report.join(page)).unwrap();
        let images = links(&html)
            .iter()
            .filter(|l| l.starts_with("img/"))
            .count();
        assert!(images >= 2, "{page} has {images} pictures");
        for l in links(&html) {
            assert!(report.join(&l).exists(), "{page}: broken link {l}");
        }
    }
    let timing = std::fs::metadata(report.join("img/regression__realtime_nnpid_timing.png"))
        .unwrap()
        .len();
    assert!(timing > 20_000, "the timing picture has {timing} bytes");
    match which("chromium") {
        Some(chromium) => {
            for (page, shot) in [
                ("index.html", "index.png"),
                ("regression__realtime_nnpid.html", "case.png"),
            ] {
                let png = dir.join(shot);
                let o = Command::new(&chromium)
                    .args([
                        "--headless",
                        "--no-sandbox",
                        "--disable-gpu",
                        &format!("--screenshot={}", png.display()),
                        "--window-size=1400,2400",
                    ])
                    .arg(format!("file://{}", report.join(page).display()))
                    .output()
                    .unwrap();
                assert!(
                    png.exists(),
                    "chromium drew no {shot}: {}",
                    String::from_utf8_lossy(&o.stderr)
                );
                assert!(
                    std::fs::metadata(&png).unwrap().len() > 30_000,
                    "{shot} is nearly blank"
                );
            }
        }
        None if std::env::var("CI").as_deref() == Ok("true") => {
            panic!("chromium is not installed and CI=true: the report must be rendered")
        }
        None => eprintln!("chromium is not installed: the report was checked but not rendered"),
    }
}

fn which(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join(name))
            .find(|f| f.exists())
    })
}

#[test]
fn baselines_are_saved_and_compared() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("baseline");
    let suite = dir.join("suite.toml");
    let schedules = repo().join("schedules");
    std::fs::write(
        &suite,
        format!(
            "name = \"b\"\n[[case]]\nname = \"ride\"\nschedule = \"{}/ride_grade_b_80kmh.toml\"\nmode = \"simulate\"\nduration_s = 5.0\n\
             [[case.expect]]\nmetric = \"ride.body_accel_wk_rms_mps2\"\nmax_vs_baseline = 1.0\n",
            schedules.display()
        ),
    )
    .unwrap();
    let (base, out) = (dir.join("base"), dir.join("runs"));
    // Without a baseline the comparison cannot hold.
    let o = skyloop(&[
        "test",
        suite.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--save-baseline",
        base.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("no baseline"));
    assert!(base.join("b/ride.json").exists());
    let o = skyloop(&[
        "test",
        suite.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--baseline",
        base.to_str().unwrap(),
        "--report",
        dir.join("r").to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let page = std::fs::read_to_string(dir.join("r/b__ride.html")).unwrap();
    assert!(
        page.contains("Against the baseline") && page.contains("+0.0 %"),
        "{page}"
    );
    // A baseline of another mode is a warning in the table and the report.
    let saved = base.join("b/ride.json");
    let text = std::fs::read_to_string(&saved).unwrap();
    std::fs::write(
        &saved,
        text.replace("\"mode\": \"simulate\"", "\"mode\": \"lockstep\""),
    )
    .unwrap();
    let o = skyloop(&[
        "test",
        suite.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--baseline",
        base.to_str().unwrap(),
        "--report",
        dir.join("r").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("warning: the baseline")
            && stdout.contains("lockstep mode (this case runs simulate)"),
        "{stdout}"
    );
    assert!(std::fs::read_to_string(dir.join("r/b__ride.html"))
        .unwrap()
        .contains("lockstep mode (this case runs simulate)"));
    // An unreadable baseline, or a folder in its place, fails naming the file; never "run with --baseline".
    for bad in ["{ \"summary\": 1 }", ""] {
        let _ = std::fs::remove_file(&saved);
        if bad.is_empty() {
            std::fs::create_dir_all(&saved).unwrap();
        } else {
            std::fs::write(&saved, bad).unwrap();
        }
        let o = skyloop(&[
            "test",
            suite.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--baseline",
            base.to_str().unwrap(),
        ]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(1), "{stdout}");
        assert!(
            stdout.contains("the baseline cannot be used")
                && stdout.contains("b/ride.json")
                && !stdout.contains("run with --baseline"),
            "{stdout}"
        );
        let _ = std::fs::remove_dir_all(&saved);
    }
    // A bad suite is exit 2 before anything runs.
    std::fs::write(
        &suite,
        "name = \"b\"\n[[case]]\nname = \"x y\"\nschedule = \"nowhere.toml\"\n",
    )
    .unwrap();
    let o = skyloop(&[
        "test",
        suite.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("suite.toml:3: key `case[0].name`"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

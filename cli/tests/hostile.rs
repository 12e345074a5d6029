//! Hostile names: a schedule, suite or manifest whose names would escape the
//! output folder or inject markup into the report is refused before anything
//! is written, naming the file, the line and the key; a planted victim folder
//! is left untouched.

mod common;

use common::{scratch, skyloop};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The shipped ride with its name replaced, written into `dir`.
fn schedule_named(dir: &Path, name: &str) -> PathBuf {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules");
    let text = std::fs::read_to_string(shipped.join("ride_grade_b_80kmh.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", shipped.display()));
    let text = text.replacen(
        "name = \"ride_grade_b_80kmh\"",
        &format!("name = {}", toml_string(name)),
        1,
    );
    assert!(
        text.contains(&toml_string(name)),
        "the fixture names its schedule"
    );
    let path = dir.join("hostile.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// A `[[case]]` of the shipped ride: its name, mode and length, and `extra` lines.
fn ride_case(name: &str, mode: &str, duration_s: f64, extra: &str) -> String {
    let ride = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/ride_grade_b_80kmh.toml");
    format!("[[case]]\nname = \"{name}\"\nschedule = \"{}\"\nmode = \"{mode}\"\nduration_s = {duration_s:?}\n{extra}", ride.display())
}

fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// A folder with a file in it, to see that nothing touches it.
fn victim(root: &Path) -> PathBuf {
    let v = root.join("victim");
    std::fs::create_dir_all(&v).unwrap();
    std::fs::write(v.join("precious.txt"), "keep me").unwrap();
    v
}

fn untouched(v: &Path) {
    let names: Vec<_> = std::fs::read_dir(v)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        names,
        vec![std::ffi::OsString::from("precious.txt")],
        "{} was touched",
        v.display()
    );
    assert_eq!(
        std::fs::read_to_string(v.join("precious.txt")).unwrap(),
        "keep me"
    );
}

#[test]
fn names_that_would_escape_the_output_folder_are_refused_and_touch_nothing() {
    let root = scratch("escape");
    let v = victim(&root);
    let deep = root.join("a/b/c");
    std::fs::create_dir_all(&deep).unwrap();
    let out = deep.join("out");
    for name in [
        v.display().to_string(),
        "../../../victim".to_string(),
        "..".to_string(),
        "s\"><img src=x onerror=alert(1)>".to_string(),
    ] {
        let schedule = schedule_named(&deep, &name);
        for args in [
            vec![
                "test",
                schedule.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--report",
                deep.join("report").to_str().unwrap(),
            ],
            vec![
                "run",
                schedule.to_str().unwrap(),
                "--mode",
                "lockstep",
                "--duration-s",
                "0.1",
            ],
            vec!["simulate", schedule.to_str().unwrap()],
        ] {
            let o = Command::new(env!("CARGO_BIN_EXE_skyloop"))
                .args(&args)
                .current_dir(&deep)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(
                o.status.code(),
                Some(2),
                "{args:?} with name {name:?}: {err}"
            );
            assert!(
                err.contains("hostile.toml") && err.contains("key `name`"),
                "{name:?}: {err}"
            );
            assert_eq!(err.lines().count(), 1, "one line: {err}");
        }
        untouched(&v);
    }
    assert!(
        !out.exists() && !deep.join("report").exists() && !deep.join("out/run").exists(),
        "nothing was written"
    );
}

#[test]
fn a_suite_name_with_markup_is_refused_and_a_manifest_cannot_lead_report_outside() {
    let root = scratch("suite");
    let v = victim(&root);
    let suite = root.join("suite.toml");
    std::fs::write(
        &suite,
        format!(
            "name = \"s\\\"><img src=x onerror=alert(1)>\"\n{}",
            ride_case("ok", "simulate", 0.1, "")
        ),
    )
    .unwrap();
    let o = skyloop(&[
        "test",
        suite.to_str().unwrap(),
        "--out",
        root.join("out").to_str().unwrap(),
        "--report",
        root.join("report").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("suite.toml:1") && err.contains("key `name`"),
        "{err}"
    );
    assert!(!root.join("report").exists());
    // A manifest whose suite climbs out of its folder.
    let out = root.join("a/b/out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(
        out.join("manifest.json"),
        r#"{"cases": [{"index": 0, "suite": "../../../victim", "name": "x", "mode": "simulate"}]}"#,
    )
    .unwrap();
    let o = skyloop(&[
        "report",
        out.to_str().unwrap(),
        "--report",
        root.join("report2").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("manifest.json") && err.contains("cases[0].suite"),
        "{err}"
    );
    untouched(&v);
}

#[test]
fn tampered_or_unreadable_verdicts_fail_their_case() {
    let root = scratch("tampered");
    let suite = root.join("suite.toml");
    std::fs::write(
        &suite,
        format!(
            "name = \"t\"\n{}",
            ride_case(
                "c",
                "simulate",
                0.2,
                "[[case.expect]]\nmetric = \"cycles\"\nmin = 200\n"
            )
        ),
    )
    .unwrap();
    let out = root.join("out");
    let o = skyloop(&[
        "test",
        suite.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let record = out.join("t/c/verdicts.json");
    let good = std::fs::read_to_string(&record).unwrap();
    let o = skyloop(&["report", out.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "the untouched record passes: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    let v: serde_json::Value = serde_json::from_str(&good).unwrap();
    let with = |key: &str, value: serde_json::Value| {
        let mut t = v.clone();
        t[key] = value;
        t.to_string()
    };
    let mut measured_text = v.clone();
    measured_text["verdicts"][0]["measured"] = serde_json::json!("200");
    let tampered = [
        ("measured as a string", measured_text.to_string()),
        (
            "verdicts as a string",
            with("verdicts", serde_json::json!("none")),
        ),
        ("the file a list", "[1, 2]".to_string()),
        ("error a number", with("error", serde_json::json!(5))),
        ("wall_s negative", with("wall_s", serde_json::json!(-1))),
        ("wall_s huge", with("wall_s", serde_json::json!(1e300))),
        (
            "another case's record",
            with("case", serde_json::json!("other")),
        ),
        ("not JSON", "{".to_string()),
    ];
    for (what, text) in tampered {
        std::fs::write(&record, text).unwrap();
        let o = skyloop(&["report", out.to_str().unwrap()]);
        let said = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(o.status.code(), Some(1), "{what}: {said}");
        assert!(
            said.contains("verdicts.json"),
            "{what}: the file is named: {said}"
        );
    }
    // A device or a FIFO in its place: refused at once, never read without end.
    std::fs::remove_file(&record).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &record).unwrap();
    let started = std::time::Instant::now();
    let o = skyloop(&["report", out.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("not a regular file"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(started.elapsed() < std::time::Duration::from_secs(5));
}

#[test]
fn a_device_or_fifo_as_schedule_is_one_line_and_exit_2() {
    let root = scratch("devices");
    let fifo = root.join("fifo.toml");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    for path in [Path::new("/dev/zero"), fifo.as_path()] {
        for args in [
            vec!["test", path.to_str().unwrap(), "--list"],
            vec!["simulate", path.to_str().unwrap()],
        ] {
            let started = std::time::Instant::now();
            let o = skyloop(&args);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert!(
                err.contains("is not a regular file") && err.lines().count() == 1,
                "{args:?}: {err}"
            );
            assert!(
                started.elapsed() < std::time::Duration::from_secs(1),
                "{args:?} took {:?}",
                started.elapsed()
            );
        }
    }
}

/// splitmix64: a fixed-seed stream of numbers for the mutated recordings.
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// A recording damaged one of the ways disks, copies and people damage files.
fn mutate(good: &[u8], mix: &mut Mix) -> Vec<u8> {
    let mut b = good.to_vec();
    match mix.below(4) {
        0 => {
            for _ in 0..1 + mix.below(8) {
                let at = mix.below(b.len());
                b[at] ^= 1 << mix.below(8);
            }
        }
        1 => b.truncate(mix.below(b.len())),
        2 => {
            // A length field gone wild: eight bytes of all ones somewhere.
            let at = mix.below(b.len().saturating_sub(8));
            b[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        }
        _ => {
            let at = mix.below(b.len().saturating_sub(8));
            b[at..at + 8].copy_from_slice(&(mix.next() >> mix.below(64)).to_le_bytes());
        }
    }
    b
}

#[test]
fn damaged_recordings_never_abort_mcap_recover_or_report() {
    let root = scratch("mcap");
    let suite = root.join("suite.toml");
    std::fs::write(
        &suite,
        format!("name = \"m\"\n{}", ride_case("c", "lockstep", 0.5, "")),
    )
    .unwrap();
    let out = root.join("out");
    let o = skyloop(&[
        "test",
        suite.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let recording = out.join("m/c/run.mcap");
    let good = std::fs::read(&recording).unwrap();
    let mut mix = Mix(20261216);
    let mutant = root.join("mutant.mcap");
    let recovered = root.join("recovered.mcap");
    let mut outcomes = std::collections::BTreeMap::new();
    for k in 0..300 {
        let bad = mutate(&good, &mut mix);
        std::fs::write(&mutant, &bad).unwrap();
        let o = skyloop(&[
            "mcap-recover",
            mutant.to_str().unwrap(),
            "--out",
            recovered.to_str().unwrap(),
        ]);
        let code = o.status.code();
        assert!(
            matches!(code, Some(0) | Some(2)),
            "mutant {k}: mcap-recover ended {:?}: {}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
        *outcomes.entry(code).or_insert(0) += 1;
        if k % 10 == 0 {
            // The same file as a case's recording: the report loses that case's plots at most.
            std::fs::write(&recording, &bad).unwrap();
            let report = root.join("report");
            let o = skyloop(&[
                "report",
                out.to_str().unwrap(),
                "--report",
                report.to_str().unwrap(),
            ]);
            assert!(
                matches!(o.status.code(), Some(0) | Some(1)),
                "mutant {k}: report ended {:?}: {}",
                o.status,
                String::from_utf8_lossy(&o.stderr)
            );
            assert!(report.join("index.html").exists(), "mutant {k}: no index");
        }
    }
    eprintln!("300 damaged recordings: mcap-recover exit codes {outcomes:?}");
    // The smallest hostile file: a header record claiming 2^64-1 bytes.
    let mut tiny = b"\x89MCAP0\r\n\x01".to_vec();
    tiny.extend_from_slice(&u64::MAX.to_le_bytes());
    tiny.resize(134, 0);
    for (what, bytes) in [
        ("2^64-1 length", tiny),
        ("empty", Vec::new()),
        ("not MCAP", b"hello, world".to_vec()),
    ] {
        std::fs::write(&mutant, &bytes).unwrap();
        let o = skyloop(&[
            "mcap-recover",
            mutant.to_str().unwrap(),
            "--out",
            recovered.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(
            err.contains("mutant.mcap") && err.lines().count() == 1,
            "{what}: {err}"
        );
    }
    // --out naming the damaged file itself, by another spelling: refused, the file intact.
    std::fs::write(&mutant, &good).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args(["mcap-recover", "mutant.mcap", "--out", "./mutant.mcap"])
        .current_dir(&root)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        std::fs::read(&mutant).unwrap(),
        good,
        "the original was left as it was"
    );
}

#[test]
fn an_interrupted_suite_fails_what_it_did_not_finish_reports_it_and_exits_3() {
    let root = scratch("interrupted");
    let mut text = String::from("name = \"i\"\n");
    for k in 0..4 {
        // Each case is slowed to about 2 s of wall time: 5 ms more controller work in 400 periods.
        let slow = "set = { inject = [{ task = \"controller\", kind = \"delay\", extra_us = 5000, from_cycle = 0, to_cycle = 399 }] }\n";
        text += &ride_case(&format!("slow{k}"), "lockstep", 1.0, slow);
    }
    let suite = root.join("suite.toml");
    std::fs::write(&suite, text).unwrap();
    let (out, junit, report) = (
        root.join("out"),
        root.join("junit.xml"),
        root.join("report"),
    );
    // What an earlier run left in the last case's folder must not pass for this run's.
    std::fs::create_dir_all(out.join("i/slow3")).unwrap();
    std::fs::write(
        out.join("i/slow3/summary.json"),
        r#"{"ride": {"body_accel_wk_rms_mps2": 0.1}}"#,
    )
    .unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_skyloop"))
        .args([
            "test",
            suite.to_str().unwrap(),
            "--jobs",
            "1",
            "--out",
            out.to_str().unwrap(),
            "--junit",
            junit.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once the first case's plant runs, a Ctrl-C.
    let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !out.join("i/slow0/plant.decisions").exists() && std::time::Instant::now() < until {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(3),
        "{said}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        said.contains("verdicts: 0 passed, 4 failed") && said.contains("interrupted"),
        "{said}"
    );
    // JUnit and the report are written for what ran, the interrupted cases failed in them.
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.matches("interrupted").count() >= 4, "{xml}");
    assert!(report.join("index.html").exists());
    for k in 0..4 {
        let r: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(format!("i/slow{k}/verdicts.json"))).unwrap(),
        )
        .unwrap();
        assert!(
            r["error"].as_str().unwrap().starts_with("interrupted"),
            "slow{k}: {r}"
        );
    }
    assert!(
        !out.join("i/slow3/summary.json").exists(),
        "the earlier run's summary is gone"
    );
}

#[test]
fn empty_duplicate_or_impossible_suites_are_refused_before_anything_runs() {
    let root = scratch("refused");
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = skyloop(&["test", empty.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "an empty folder: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let case = |extra: &str| ride_case("c", "simulate", 0.1, extra);
    let (a, b) = (root.join("a.toml"), root.join("b.toml"));
    std::fs::write(&a, format!("name = \"same\"\n{}", case(""))).unwrap();
    std::fs::write(&b, format!("name = \"same\"\n{}", case(""))).unwrap();
    for paths in [
        vec![a.to_str().unwrap(), b.to_str().unwrap()],
        vec![a.to_str().unwrap(), a.to_str().unwrap()],
    ] {
        let mut args = vec!["test"];
        args.extend(&paths);
        let o = skyloop(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{paths:?}: {err}");
        assert!(err.contains("each suite needs a name of its own"), "{err}");
    }
    // A timing figure from a simulate case could never be measured: refused at load.
    std::fs::write(
        &a,
        format!(
            "name = \"t\"\n{}",
            case("[[case.expect]]\nmetric = \"timing.deadline_misses\"\nmax = 0\n")
        ),
    )
    .unwrap();
    let o = skyloop(&["test", a.to_str().unwrap(), "--list"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("a.toml")
            && err.contains("timing.deadline_misses")
            && err.contains("simulate"),
        "{err}"
    );
}

#[test]
fn links_planted_in_the_output_folders_are_replaced_not_followed() {
    let root = scratch("links");
    let v = victim(&root);
    let (out, report, base) = (root.join("out"), root.join("report"), root.join("base"));
    for d in [&out, &report, &base] {
        std::fs::create_dir_all(d).unwrap();
    }
    // Where the suite's folders and the report's files will go, links to the victim.
    std::os::unix::fs::symlink(&v, out.join("s")).unwrap();
    std::os::unix::fs::symlink(&v, report.join("img")).unwrap();
    std::os::unix::fs::symlink(&v, report.join("data")).unwrap();
    std::os::unix::fs::symlink(v.join("precious.txt"), report.join("index.html")).unwrap();
    std::os::unix::fs::symlink(v.join("precious.txt"), report.join("s__ride.html")).unwrap();
    std::os::unix::fs::symlink(&v, base.join("s")).unwrap();
    let suite = root.join("s.toml");
    std::fs::write(
        &suite,
        format!("name = \"s\"\n{}", ride_case("ride", "simulate", 1.0, "")),
    )
    .unwrap();
    let o = skyloop(&[
        "test",
        suite.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--save-baseline",
        base.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    untouched(&v);
    for p in [
        out.join("s"),
        report.join("img"),
        report.join("index.html"),
        base.join("s"),
    ] {
        assert!(
            !std::fs::symlink_metadata(&p)
                .unwrap()
                .file_type()
                .is_symlink(),
            "{} is still a link",
            p.display()
        );
    }
    assert!(std::fs::read_to_string(report.join("index.html"))
        .unwrap()
        .contains("<h1>skyloop test</h1>"));
    assert!(out.join("s/ride/verdicts.json").is_file() && base.join("s/ride.json").is_file());
}

/// Peak memory (kB) and wall time (s) of `skyloop ARGS`, as `/usr/bin/time -v` reports them.
fn time_v(args: &[&str]) -> (u64, f64, Output) {
    let o = Command::new("/usr/bin/time")
        .arg("-v")
        .arg(env!("CARGO_BIN_EXE_skyloop"))
        .args(args)
        .output()
        .expect("/usr/bin/time (Debian's time package) runs");
    let err = String::from_utf8_lossy(&o.stderr);
    let field = |name: &str| {
        err.lines()
            .find_map(|l| l.trim().strip_prefix(name))
            .unwrap_or_else(|| panic!("no `{name}` in {err}"))
            .trim()
            .to_string()
    };
    let kb: u64 = field("Maximum resident set size (kbytes):")
        .parse()
        .unwrap();
    let wall = field("Elapsed (wall clock) time (h:mm:ss or m:ss):");
    let wall_s = wall
        .split(':')
        .fold(0.0, |acc, p| acc * 60.0 + p.parse::<f64>().unwrap());
    (kb, wall_s, o)
}

#[test]
fn a_sweep_of_ten_thousand_cases_lists_and_runs_one_in_memory_independent_of_its_size() {
    let root = scratch("sweep");
    let suite = root.join("big.toml");
    std::fs::write(
        &suite,
        format!(
            "name = \"big\"\n{}[case.sweep]\n\"road.seed\" = {{ range = [1, 10000] }}\n",
            ride_case("ride", "simulate", 40.0, "")
        ),
    )
    .unwrap();
    let (list_kb, list_s, o) = time_v(&["test", suite.to_str().unwrap(), "--list"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 10_000);
    let out = root.join("out");
    let (index_kb, index_s, o) = time_v(&[
        "test",
        suite.to_str().unwrap(),
        "--index",
        "9999",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(out.join("big/ride.seed=10000/verdicts.json").is_file());
    println!("10 000-case sweep over the 40 s ride: --list {list_s:.2} s, {} MB; --index 9999 {index_s:.2} s, {} MB", list_kb / 1024, index_kb / 1024);
    // Memory, not speed, is what the machine does not change.
    assert!(list_kb < 200 * 1024, "--list took {list_kb} kB");
    assert!(index_kb < 100 * 1024, "--index took {index_kb} kB");
}

/// The writers of `replay`, `export-fmu` and `a2l`: never into the run being
/// read, never through a planted link, never over a device; each refusal is
/// one line and exit 2.
#[test]
fn replay_export_and_a2l_never_write_where_they_should_not() {
    let dir = scratch("writers");
    let v = dir.join("victim");
    std::fs::write(&v, "mine").unwrap();
    let ride = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/ride_grade_b_80kmh.toml");
    let run = dir.join("run");
    let o = skyloop(&[
        "run",
        ride.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration-s",
        "0.5",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = std::fs::read(run.join("summary.json")).unwrap();
    // Onto the run itself: refused, the run's summary untouched.
    let o = skyloop(&[
        "replay",
        run.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--out is the run folder itself"), "{err}");
    assert_eq!(std::fs::read(run.join("summary.json")).unwrap(), before);
    // A link planted at the default folder is replaced, not written through.
    std::os::unix::fs::symlink(&dir, run.join("replay")).unwrap();
    let o = skyloop(&["replay", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(run.join("replay/summary.json").is_file());
    assert!(
        !dir.join("summary.json").exists(),
        "written through the link"
    );
    // A device as the FMU: refused, the device still a device.
    let o = skyloop(&["export-fmu", ride.to_str().unwrap(), "--out", "/dev/null"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("/dev/null: is a device"), "{err}");
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    // An A2L whose path is a link to the victim: the link is replaced.
    let a2l = dir.join("x.a2l");
    std::os::unix::fs::symlink(&v, &a2l).unwrap();
    let o = skyloop(&[
        "a2l",
        ride.to_str().unwrap(),
        "--out",
        a2l.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&v).unwrap(), "mine");
    assert!(std::fs::read_to_string(&a2l)
        .unwrap()
        .contains("ASAP2_VERSION"));
    // An A2L's listen address is an IP and a port, nothing more.
    let o = skyloop(&[
        "a2l",
        ride.to_str().unwrap(),
        "--listen",
        "1.2.3.4:5555\"\n/begin XCP_ON_UDP_IP",
        "--out",
        dir.join("y.a2l").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("is not an IP address and port"), "{err}");
    assert!(!dir.join("y.a2l").exists());
    // Nothing half-written left beside them.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

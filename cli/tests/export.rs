//! `skyloop export --mdf4`: a run's recording as ASAM MDF 4, read back with
//! asammdf, a reader that knows nothing of skyloop, and compared value for
//! value and unit for unit with the recording read by the Python `mcap`
//! package (`tests/mdf4_check.py`), for both recording encodings. Bad input
//! ends in a one-line error naming the file, with exit status 2; a damaged
//! recording is exported up to its damage or refused, never an abort.

mod common;

use common::{schedules, scratch, scratch_path, skyloop};

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// Whether python3 has asammdf and the mcap readers; under CI it must.
fn readers_installed() -> bool {
    let probe = Command::new("python3")
        .args(["-c", "import asammdf, mcap, mcap_protobuf"])
        .output();
    if probe.as_ref().is_ok_and(|o| o.status.success()) {
        return true;
    }
    let why = match &probe {
        Err(e) => format!("python3: {e}"),
        Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
    };
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI needs python3 with asammdf, mcap and mcap-protobuf-support (scripts/test installs them): {why}"
    );
    eprintln!("asammdf or mcap is not installed: the export is not read back ({why})");
    false
}

fn lockstep_run(out: &Path, set: &[&str]) {
    let schedule = schedules().join("ride_grade_b_80kmh.toml");
    let mut args = vec![
        "run",
        schedule.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration-s",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    for s in set {
        args.extend(["--set", s]);
    }
    let o = skyloop(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// What `mdf4_check.py` compared, or its failure.
fn check(mcap: &Path, mf4: &Path) -> Value {
    let o = Command::new("python3")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/mdf4_check.py"))
        .arg(mcap)
        .arg(mf4)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests"))
        .output()
        .expect("python3 runs");
    assert!(
        o.status.success(),
        "the export differs from the recording: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap()
}

#[test]
fn an_export_reads_back_in_asammdf_equal_to_the_recording_with_its_units() {
    if !readers_installed() {
        return;
    }
    for (name, set) in [
        ("protobuf", &[][..]),
        ("json", &["record.encoding=json"][..]),
    ] {
        let run = scratch(name);
        lockstep_run(&run, set);
        let mf4 = run.join("run.mf4");
        let o = skyloop(&[
            "export",
            run.to_str().unwrap(),
            "--mdf4",
            mf4.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let c = check(&run.join("run.mcap"), &mf4);
        assert_eq!(c["groups"], 5, "{name}: {c}");
        // The channels of the five topics, each of 1000 samples.
        assert_eq!(c["channels"], 77, "{name}: {c}");
        assert_eq!(c["values"], 77 * 1000, "{name}: {c}");
        for unit in [
            "m", "m/s", "m/s^2", "rad", "rad/s", "rad/s^2", "N", "A", "us",
        ] {
            assert!(
                c["units"][unit].as_u64() > Some(0),
                "{name}: no {unit}: {c}"
            );
        }
        // A second export replaces the file, whole.
        let o = skyloop(&[
            "export",
            run.to_str().unwrap(),
            "--mdf4",
            mf4.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

/// A bus of a device under test, decoded with its DBC on `/can/signals/MESSAGE`.
const DBC: &str = r#"VERSION ""
NS_ :
BS_:
BU_: BENCH DUT
BO_ 288 Acc: 8 BENCH
 SG_ AccFl : 0|12@1- (0.02,0) [-40|40] "m/s^2" DUT
 SG_ Speed : 16|16@1+ (0.01,0) [0|655.35] "km/h" DUT
BO_ 512 Cmd: 8 DUT
 SG_ IFl : 0|16@1+ (1,0) [0|2500] "mA" BENCH
 SG_ IFr : 16|16@1+ (1,0) [0|2500] "mA" BENCH
 SG_ IRl : 32|16@1+ (1,0) [0|2500] "mA" BENCH
 SG_ IRr : 48|16@1+ (1,0) [0|2500] "mA" BENCH
BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_ "GenMsgCycleTime" BO_ 288 20;
BA_ "GenMsgCycleTime" BO_ 512 10;
"#;

/// Records `run.mcap` in `dir` as a bench facing the DBC's device would:
/// `cycles` cycles, each with a frame of both messages.
fn record_bus(dir: &Path, cycles: u64) {
    use skyloop_io::can::codec::Database;
    use skyloop_io::can::plan::{BusConfig, BusPlan};
    use skyloop_io::record::{
        CanFrameRecord, CycleRecord, FrameTap, RecordOptions, Recorder, Taps,
    };
    let db = Database::parse(Path::new("dut.dbc"), DBC).unwrap();
    let config = BusConfig {
        dbc: "dut.dbc".into(),
        ecu: "DUT".into(),
        map: ["IFl", "IFr", "IRl", "IRr"]
            .iter()
            .zip([
                "current_fl_a",
                "current_fr_a",
                "current_rl_a",
                "current_rr_a",
            ])
            .map(|(a, b)| (format!("Cmd.{a}"), b.to_string()))
            .collect(),
        timeout_periods: 2.5,
        ..BusConfig::default()
    };
    let tap = FrameTap::with_capacity(1024);
    let taps = Taps {
        can: Some(tap.clone()),
        bus: Some(BusPlan::resolve_in(&db, &config).unwrap()),
        ..Taps::default()
    };
    let rec = Recorder::start_with_taps(
        &dir.join("run.mcap"),
        1024,
        "bus",
        1_000_000,
        RecordOptions::default(),
        taps,
    )
    .unwrap();
    for c in 0..cycles {
        rec.push(CycleRecord::at(c, c, 0));
        let k = c as u8;
        tap.push(CanFrameRecord::new(
            c,
            c,
            288,
            &[k, 0x0f, k, 0x23, 0, 0, 0, 0],
            false,
            false,
        ));
        tap.push(CanFrameRecord::new(
            c,
            c,
            512,
            &[k, 5, 0, k, 0, 0, 0xc4, 9],
            false,
            true,
        ));
    }
    // Too short to decode: on /can/frames only.
    tap.push(CanFrameRecord::new(
        cycles,
        cycles,
        512,
        &[1, 2],
        false,
        true,
    ));
    let (_, error) = rec.finish();
    assert!(error.is_none(), "{error:?}");
}

#[test]
fn a_decoded_bus_exports_as_a_group_per_message_in_its_dbc_units() {
    if !readers_installed() {
        return;
    }
    let run = scratch("bus");
    record_bus(&run, 50);
    let mf4 = run.join("run.mf4");
    let o = skyloop(&[
        "export",
        run.to_str().unwrap(),
        "--mdf4",
        mf4.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("/can/signals/Acc (3 channels, 50 records)")
            && e.contains("/can/signals/Cmd (5 channels, 50 records)"),
        "{e}"
    );
    let c = check(&run.join("run.mcap"), &mf4);
    // Four of the five topics (no command was taken up) and the two messages.
    assert_eq!(c["groups"], 6, "{c}");
    for unit in ["km/h", "mA", "m/s^2"] {
        assert!(c["units"][unit].as_u64() > Some(0), "no {unit}: {c}");
    }
}

/// Runs `skyloop export RUN --mdf4 OUT` expecting exit status 2 and a one-line error with `says`.
fn refused(run: &Path, out: &Path, says: &str) {
    let o = skyloop(&[
        "export",
        run.to_str().unwrap(),
        "--mdf4",
        out.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(e.contains(says), "wanted {says:?}: {e}");
}

#[test]
fn a_missing_or_damaged_run_and_a_device_or_folder_as_output_are_refused() {
    let dir = scratch("bad");
    let out = dir.join("x.mf4");
    let missing = scratch_path("no_such_run");
    refused(
        &missing,
        &out,
        &format!("{}", missing.join("run.mcap").display()),
    );
    std::fs::write(dir.join("run.mcap"), b"not a recording").unwrap();
    refused(&dir, &out, "run.mcap: not an MCAP file");
    // A recording of none of the exported topics.
    let empty = scratch("empty");
    let rec = skyloop_io::record::Recorder::start_with_taps(
        &empty.join("run.mcap"),
        4,
        "empty",
        1_000_000,
        skyloop_io::record::RecordOptions::default(),
        skyloop_io::record::Taps::default(),
    )
    .unwrap();
    assert!(rec.finish().1.is_none());
    refused(&empty, &out, "run.mcap: no message on any of /plant/state");
    // The magic and then nothing a reader can use.
    std::fs::write(dir.join("run.mcap"), b"\x89MCAP0\r\n\x01\xff\xff").unwrap();
    refused(&dir, &out, "run.mcap: ");
    assert!(!out.exists(), "nothing is left of a failed export");
    let run = scratch("bad_out");
    lockstep_run(&run, &[]);
    refused(&run, Path::new("/dev/null"), "/dev/null: is a device");
    refused(&run, &dir, "is a folder");
    let only = std::fs::read_dir(&run).unwrap().count();
    refused(&run, &run.join("no_dir/x.mf4"), "cannot create");
    assert_eq!(std::fs::read_dir(&run).unwrap().count(), only);
    // Damaged recordings: each one exported up to its damage or refused, never an abort.
    let good = std::fs::read(run.join("run.mcap")).unwrap();
    let mutant = scratch("mutant");
    let mut x = 0x2026_1223_u64;
    let mut next = move |n: usize| {
        // xorshift64: the same mutants on every machine.
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x % n.max(1) as u64) as usize
    };
    let mut codes = std::collections::BTreeMap::new();
    for k in 0..60 {
        let mut b = good.clone();
        match k % 3 {
            0 => b.truncate(next(b.len())),
            1 => {
                let at = next(b.len() - 8);
                b[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
            }
            _ => {
                for _ in 0..8 {
                    let at = next(b.len());
                    b[at] ^= 1 << next(8);
                }
            }
        }
        std::fs::write(mutant.join("run.mcap"), &b).unwrap();
        let o = skyloop(&[
            "export",
            mutant.to_str().unwrap(),
            "--mdf4",
            mutant.join("x.mf4").to_str().unwrap(),
        ]);
        let code = o.status.code();
        assert!(
            matches!(code, Some(0) | Some(2)),
            "mutant {k}: export ended {:?}: {}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
        *codes.entry(code).or_insert(0) += 1;
    }
    eprintln!("60 damaged recordings: export exit codes {codes:?}");
}

//! Property tests on stable Rust (proptest): arbitrary bytes and arbitrary
//! mutations of the shipped schedules and parameter files never panic the
//! loader, which answers with a schedule or one error line, and a schedule that
//! loads runs without panicking (a state gone non-finite is reported, not
//! hidden); arbitrary command sequences never make the plant apply a command
//! that answers a frame it has not sent.

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use skyloop_io::messages::CommandMsg;
use skyloop_runtime::closed_loop::{simulate, CommandSlot, TakeUpOutcome};
use skyloop_schedule::Schedule;

fn shipped(name: &str) -> (PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../schedules")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    (path, text)
}

fn load(path: &Path, text: &str) {
    // Either a schedule or one line naming the file.
    if let Err(e) = Schedule::resolve_text(path, text, &[], None) {
        let line = e.to_string();
        assert!(!line.contains('\n'), "more than one line: {line}");
        // It names the schedule, or the file a mutated path now points at.
        assert!(
            !e.file.as_os_str().is_empty() && line.starts_with(&e.file.display().to_string()),
            "names no file: {line}"
        );
        assert!(line.len() < 1200, "{} characters", line.len());
    }
}

/// Values that have broken parsers: huge, tiny, negative, non-numbers, other types.
fn nasty() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("1e-300".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("18446744073709551615".to_string()),
        Just("4611686018427387904".to_string()),
        Just("\"x\"".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        Just("true".to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<i64>().prop_map(|v| v.to_string()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn any_value_in_place_of_any_value_loads_or_names_its_key(line in 0usize..40, value in nasty(), which in 0usize..2) {
        let (path, text) = shipped(["ride_grade_b_80kmh.toml", "snaking_50kmh.toml"][which]);
        let lines: Vec<&str> = text.lines().collect();
        let k = line % lines.len();
        let mutated: Vec<String> = lines.iter().enumerate().map(|(i, l)| {
            match (i == k, l.split_once('=')) {
                (true, Some((key, _))) => format!("{key}= {value}"),
                _ => l.to_string(),
            }
        }).collect();
        load(&path, &mutated.join("\n"));
    }

    #[test]
    fn lines_dropped_doubled_or_cut_load_or_name_their_key(line in 0usize..40, how in 0usize..3, cut in 0usize..40) {
        let (path, text) = shipped("ride_grade_b_80kmh.toml");
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let k = line % lines.len();
        match how {
            0 => { lines.remove(k); }
            1 => { let l = lines[k].clone(); lines.insert(k, l); }
            _ => { let l = &lines[k]; lines[k] = l.chars().take(cut).collect(); }
        }
        load(&path, &lines.join("\n"));
    }

    #[test]
    fn arbitrary_bytes_load_or_give_one_line(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let (path, _) = shipped("ride_grade_b_80kmh.toml");
        load(&path, &String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn no_command_answering_an_unsent_frame_is_ever_applied(ops in proptest::collection::vec((0u8..3, any::<u64>(), 0u64..8), 1..300)) {
        let mut slot = CommandSlot::new(1, 20, 20, 0.3);
        let mut last_sent: Option<u64> = None;
        let mut k = 0u64;
        for (op, value, small) in ops {
            match op {
                // The plant sends its next frame and steps.
                0 => { last_sent = Some(k); k += 1; let a = slot.select(k, 0); if let Some((c, _)) = a.command { prop_assert!(c < k); } }
                // A command for a nearby frame, maybe not sent yet.
                1 => { let c = k.saturating_sub(small) + small / 2; check(&mut slot, c, last_sent)?; }
                // A forged command with any frame number.
                _ => check(&mut slot, value, last_sent)?,
            }
            if let Some(c) = slot.latched() {
                prop_assert!(last_sent.is_some_and(|s| c.cycle <= s), "latched {} with last frame {:?}", c.cycle, last_sent);
            }
        }
    }
}

/// The parameter files a schedule names, each as the schedule spells its path.
const PARAMETER_FILES: [&str; 5] = [
    "../plant/params/light_bus.toml",
    "../plant/params/mr_damper_paper_table1.toml",
    "../plant/params/sensors_bench.toml",
    "../controller/params/ecu_light_bus.toml",
    "../plant/params/mr_damper_spencer1997.toml",
];

/// Loads the ride schedule with parameter file `which` replaced by `text`, written
/// to a temporary folder; a schedule that loads is run for a tenth of a second.
fn load_with_parameters(which: usize, text: &str) -> Result<(), TestCaseError> {
    let (schedule_path, schedule) = shipped("ride_grade_b_80kmh.toml");
    let name = PARAMETER_FILES[which];
    let dir = std::env::temp_dir().join(format!(
        "skyloop-fuzz-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(Path::new(name).file_name().unwrap());
    std::fs::write(&file, text).unwrap();
    // The Spencer damper is not in the shipped schedule: it takes the damper's place.
    let spelled = if which == 4 { PARAMETER_FILES[1] } else { name };
    let schedule = schedule.replace(
        &format!("\"{spelled}\""),
        &format!("{:?}", file.display().to_string()),
    );
    let result = Schedule::resolve_text(
        &schedule_path,
        &format!("{schedule}\n[run]\nduration_s = 0.1\n"),
        &[],
        None,
    );
    let _ = std::fs::remove_dir_all(&dir);
    match result {
        Err(e) => {
            let line = e.to_string();
            prop_assert!(!line.contains('\n'), "more than one line: {}", line);
            prop_assert!(
                line.starts_with(&file.display().to_string())
                    || line.starts_with(&e.file.display().to_string()),
                "names no file: {}",
                line
            );
            prop_assert!(line.len() < 1200, "{} characters", line.len());
        }
        Ok(r) => {
            let s = &r.schedule;
            let trace = simulate(s, s.controller, None).unwrap();
            // Read from the recorded signals, not from the loop's own verdict:
            // every value recorded before the end is finite and every command
            // a current; the run is whole unless it names a
            // non-finite value, recorded as its last sample, at that very cycle.
            let n = trace.time_s.len();
            let good = n - trace.non_finite.is_some() as usize;
            let signals = [
                &trace.heave_accel_mps2,
                &trace.pitch_accel_radps2,
                &trace.roll_accel_radps2,
                &trace.roll_rad,
                &trace.yaw_rate_radps,
            ];
            prop_assert!(
                signals
                    .iter()
                    .all(|v| v.len() == n && v[..good].iter().all(|x| x.is_finite())),
                "a recorded signal is not finite"
            );
            prop_assert!(
                trace.tyre_force_n[..good]
                    .iter()
                    .chain(&trace.deflection_m[..good])
                    .flatten()
                    .all(|x| x.is_finite()),
                "a recorded force or deflection is not finite"
            );
            prop_assert!(
                trace
                    .current_a
                    .iter()
                    .flatten()
                    .all(|a| a.is_finite() && *a >= 0.0),
                "a current command is not a finite current"
            );
            match trace.non_finite {
                None => prop_assert_eq!(n as u64, s.cycles()),
                Some((cycle, field, value)) => {
                    prop_assert!(
                        !value.is_finite(),
                        "{} = {} is called non-finite",
                        field,
                        value
                    );
                    prop_assert!(
                        n as u64 == cycle + 1 && cycle < s.cycles(),
                        "stopped after {} cycles, named cycle {}",
                        n,
                        cycle
                    );
                }
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn any_value_in_any_parameter_file_loads_and_runs_or_names_its_key(which in 0usize..5, line in 0usize..200, value in nasty()) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules").join(PARAMETER_FILES[which]);
        let text = std::fs::read_to_string(path).unwrap();
        // Only lines that set a value: a comment mutated is no test.
        let settings: Vec<&str> = text.lines().filter(|l| !l.trim_start().starts_with('#') && l.contains('=')).collect();
        let k = line % settings.len();
        let mutated: Vec<String> = text.lines().map(|l| {
            match (std::ptr::eq(l, settings[k]), l.split_once('=')) {
                (true, Some((key, _))) => format!("{key}= {value}"),
                _ => l.to_string(),
            }
        }).collect();
        load_with_parameters(which, &mutated.join("\n"))?;
    }

    #[test]
    fn arbitrary_bytes_as_a_parameter_file_give_one_line(which in 0usize..5, bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        load_with_parameters(which, &String::from_utf8_lossy(&bytes))?;
    }
}

fn check(slot: &mut CommandSlot, cycle: u64, last_sent: Option<u64>) -> Result<(), TestCaseError> {
    let cmd = CommandMsg {
        task_cycle: cycle ^ 0x5555,
        ..CommandMsg::new(cycle, [1.0; 4], 0)
    };
    let r = slot.take_up(cmd, last_sent);
    if last_sent.is_none_or(|s| cycle > s) {
        prop_assert_eq!(r, TakeUpOutcome::Unmatched);
    }
    Ok(())
}

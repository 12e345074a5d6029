//! Loading suites: their files, their cases and sweeps, each case checked.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use skyloop_core::params::{parse_toml, read_file, Checker, ParamError};

use super::sweep::{combinations, name_part, MAX_CASES};

use skyloop_schedule::expect::{check_all, RawExpect};
use skyloop_schedule::{Expectation, Mode, Override, RunOptions, Schedule, Transport};

/// How a case runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CaseMode {
    /// One process, as fast as possible (`skyloop simulate`).
    Simulate,
    /// Two processes in lockstep.
    Lockstep,
    /// Two processes against the wall clock: runs alone, since it measures the machine.
    Realtime,
}

impl CaseMode {
    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            CaseMode::Simulate => "simulate",
            CaseMode::Lockstep => "lockstep",
            CaseMode::Realtime => "realtime",
        }
    }
}

/// One case, checked: what it runs, not yet the schedule it runs (a suite of
/// ten thousand cases over a long road holds no road profile until a case runs).
#[derive(Debug, Clone)]
pub struct Case {
    /// Its name, unique in its suite.
    pub name: String,
    /// The schedule file.
    pub schedule: PathBuf,
    /// Overrides of schedule keys.
    pub overrides: Vec<Override>,
    /// How it runs.
    pub mode: CaseMode,
    /// Transport, interface and length.
    pub run: RunOptions,
    /// The schedule's expectations and the case's own.
    pub expectations: Vec<Expectation>,
    /// The `[[case]]` it came from, when it is one of a sweep.
    pub base: String,
    /// The swept keys and this case's values, as written (empty outside a sweep);
    /// a swept table's keys each on their own.
    pub sweep: Vec<(String, String)>,
    /// Whether a simulate case keeps every cycle's signals for the report's
    /// plots (`trace`): by default a case does and a sweep's cases do not,
    /// since hundreds of them would hold gigabytes for plots nobody draws.
    /// A lockstep or realtime case records every cycle in `run.mcap` anyway.
    pub trace: bool,
    /// Held out of training (`held_out = true`): a part of an envelope that
    /// judges how a trained law does on what it never saw. `skyloop train`
    /// given this suite scores the network on it each epoch and never trains
    /// on it; the report marks it.
    pub held_out: bool,
}

/// A loaded suite.
#[derive(Debug, Clone)]
pub struct Suite {
    /// Its name.
    pub name: String,
    /// The file.
    pub path: PathBuf,
    /// What it tests, in its author's words (`description`), printed as it starts.
    pub description: Option<String>,
    /// Its cases, in file order.
    pub cases: Vec<Case>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuite {
    name: Option<String>,
    description: Option<String>,
    case: Vec<RawCase>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: String,
    schedule: PathBuf,
    mode: Option<CaseMode>,
    transport: Option<Transport>,
    can_iface: Option<String>,
    duration_s: Option<f64>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    expect: Vec<RawExpect>,
    #[serde(default)]
    sweep: toml::Table,
    trace: Option<bool>,
    #[serde(default)]
    held_out: bool,
}

fn flatten(prefix: &str, t: &toml::Table, out: &mut Vec<Override>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        out.push(Override {
            key,
            value: v.clone(),
        });
    }
}

fn mode_of(m: Mode) -> CaseMode {
    match m {
        Mode::Realtime => CaseMode::Realtime,
        Mode::Lockstep => CaseMode::Lockstep,
    }
}

impl Case {
    /// The schedule this case runs, with its overrides and run options.
    pub fn resolve(&self) -> Result<skyloop_schedule::Resolved, ParamError> {
        Schedule::resolve(&self.schedule, &self.overrides, Some(self.run.clone()))
    }
}

impl Suite {
    /// Loads every suite named by `paths` (suites, schedules, or folders of them).
    pub fn load_all(paths: &[PathBuf]) -> Result<Vec<Suite>, ParamError> {
        let mut suites = Vec::new();
        for p in paths {
            if p.is_dir() {
                let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                    .map_err(|e| ParamError {
                        file: p.clone(),
                        line: None,
                        key: String::new(),
                        problem: format!("cannot read the folder: {e}"),
                    })?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|f| f.extension().is_some_and(|x| x == "toml"))
                    .collect();
                files.sort();
                for f in files {
                    suites.push(Suite::load(&f)?);
                }
            } else {
                suites.push(Suite::load(p)?);
            }
        }
        // Each suite's cases go to a folder of its name: two of one name would share it.
        for (k, s) in suites.iter().enumerate() {
            if let Some(first) = suites[..k].iter().find(|o| o.name == s.name) {
                let why = if first.path == s.path {
                    "is given twice".to_string()
                } else {
                    format!("has the name `{}` of {} too", s.name, first.path.display())
                };
                return Err(ParamError {
                    file: s.path.clone(),
                    line: None,
                    key: "name".into(),
                    problem: format!("the suite {why}; each suite needs a name of its own"),
                });
            }
        }
        Ok(suites)
    }

    /// Loads one suite file, or a schedule as a suite of one case.
    pub fn load(path: &Path) -> Result<Suite, ParamError> {
        let text = read_file(path)?;
        let table: toml::Table = parse_toml(path, &text)?;
        let stem = skyloop_schedule::names::from_text(
            &path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
        );
        if !table.contains_key("case") {
            let checked = Schedule::check_text(path, &text, &[], None)?;
            let case = Case {
                name: checked.name.clone(),
                schedule: path.to_path_buf(),
                overrides: Vec::new(),
                mode: mode_of(checked.run.mode),
                run: checked.run,
                expectations: checked.expectations,
                base: checked.name,
                sweep: Vec::new(),
                trace: true,
                held_out: false,
            };
            return Ok(Suite {
                name: stem,
                path: path.to_path_buf(),
                description: None,
                cases: vec![case],
            });
        }
        let raw: RawSuite = parse_toml(path, &text)?;
        let c = Checker::with_text(path, &text);
        if raw.case.len() > MAX_CASES {
            return Err(c.error(
                "case",
                format!("at most {MAX_CASES} cases, got {}", raw.case.len()),
            ));
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut cases: Vec<Case> = Vec::new();
        let mut names = std::collections::HashSet::new();
        for (k, rc) in raw.case.iter().enumerate() {
            let cc = c.table(&format!("case[{k}]"));
            skyloop_schedule::names::check(&rc.name).map_err(|why| cc.error("name", why))?;
            if cases.iter().any(|o| o.base == rc.name) {
                return Err(cc.error("name", format!("`{}` names two cases", rc.name)));
            }
            let schedule = dir.join(&rc.schedule);
            // Read once for all of a sweep's cases.
            let schedule_text = read_file(&schedule)?;
            let mut overrides = Vec::new();
            flatten("", &rc.set, &mut overrides);
            let mode = rc.mode.unwrap_or(CaseMode::Lockstep);
            let run = RunOptions {
                mode: if mode == CaseMode::Realtime {
                    Mode::Realtime
                } else {
                    Mode::Lockstep
                },
                transport: rc.transport.unwrap_or_default(),
                can_iface: rc
                    .can_iface
                    .clone()
                    .unwrap_or_else(|| RunOptions::default().can_iface),
                duration_s: rc.duration_s,
                lockstep_cpu: None,
                lockstep_silence_s: None,
                lockstep_speed_max: None,
            };
            if mode == CaseMode::Simulate && run.transport == Transport::Can {
                return Err(cc.error(
                    "transport",
                    "a simulate case has no link: use mode = \"lockstep\" for CAN",
                ));
            }
            let own = check_all(&cc, "expect", &rc.expect)?;
            for (suffix, values) in combinations(&cc, &rc.sweep)? {
                // A swept table sets each of its keys: `controller = [{ law =
                // "constant", currents_a = [0.0, 0.0, 0.0, 0.0] }, ...]`.
                let values: Vec<(String, toml::Value)> = values
                    .iter()
                    .flat_map(|(key, value)| match value {
                        toml::Value::Table(t) => {
                            let mut out = Vec::new();
                            flatten(key, t, &mut out);
                            out.into_iter().map(|o| (o.key, o.value)).collect()
                        }
                        _ => vec![(key.clone(), value.clone())],
                    })
                    .collect();
                let mut overrides = overrides.clone();
                overrides.extend(values.iter().map(|(key, value)| Override {
                    key: key.clone(),
                    value: value.clone(),
                }));
                let mut expectations =
                    Schedule::check_text(&schedule, &schedule_text, &overrides, Some(run.clone()))?
                        .expectations;
                expectations.extend(own.iter().cloned());
                let (simulate, realtime, can) = (
                    mode == CaseMode::Simulate,
                    mode == CaseMode::Realtime,
                    run.transport == Transport::Can,
                );
                if let Some(why) = expectations
                    .iter()
                    .find_map(|e| skyloop_schedule::expect::unavailable(e, simulate, realtime, can))
                {
                    return Err(cc.error("expect", format!("case `{}` cannot give {why}", rc.name)));
                }
                let sweep = values
                    .iter()
                    .map(|(k, v)| (k.clone(), name_part(v)))
                    .collect();
                let name = format!("{}{suffix}", rc.name);
                skyloop_schedule::names::check(&name)
                    .map_err(|why| cc.error("sweep", format!("a case it gives: {why}")))?;
                if !names.insert(name.clone()) {
                    return Err(cc.error(
                        "sweep",
                        format!("gives two cases named `{name}`: a value is repeated"),
                    ));
                }
                if cases.len() >= MAX_CASES {
                    return Err(c.error(
                        "case",
                        format!("the sweeps give more than {MAX_CASES} cases"),
                    ));
                }
                cases.push(Case {
                    name,
                    schedule: schedule.clone(),
                    overrides,
                    mode,
                    run: run.clone(),
                    expectations,
                    base: rc.name.clone(),
                    sweep,
                    trace: rc.trace.unwrap_or(rc.sweep.is_empty()),
                    held_out: rc.held_out,
                });
            }
        }
        if let Some(n) = &raw.name {
            skyloop_schedule::names::check(n).map_err(|why| c.error("name", why))?;
        }
        Ok(Suite {
            name: raw.name.unwrap_or(stem),
            path: path.to_path_buf(),
            description: raw.description,
            cases,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<Suite, ParamError> {
        let dir = std::env::temp_dir().join(format!(
            "skyloop-suite-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let schedules = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules");
        let path = dir.join("suite.toml");
        std::fs::write(
            &path,
            text.replace("SCHEDULES", &schedules.display().to_string()),
        )
        .unwrap();
        let s = Suite::load(&path);
        let _ = std::fs::remove_dir_all(&dir);
        s
    }

    const SWEEP: &str = r#"
[[case]]
name = "ride"
schedule = "SCHEDULES/ride_grade_b_80kmh.toml"
mode = "simulate"
[case.sweep]
"controller.law" = ["passive", "nnpid"]
"road.seed" = { range = [3, 5] }
"#;

    #[test]
    fn a_sweep_is_the_product_of_its_values_last_key_fastest() {
        let s = load(SWEEP).unwrap();
        let names: Vec<&str> = s.cases.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "ride.law=passive.seed=3",
                "ride.law=passive.seed=4",
                "ride.law=passive.seed=5",
                "ride.law=nnpid.seed=3",
                "ride.law=nnpid.seed=4",
                "ride.law=nnpid.seed=5",
            ]
        );
        // Each case's schedule really has its values.
        let c = &s.cases[4];
        assert_eq!(c.resolve().unwrap().schedule.controller.name(), "nnpid");
        assert_eq!(
            c.sweep,
            [
                ("controller.law".to_string(), "nnpid".to_string()),
                ("road.seed".to_string(), "4".to_string())
            ]
        );
        // The seed reaches the road: two seeds, two roads; one seed, one road under both laws.
        let road = |i: usize| format!("{:?}", s.cases[i].resolve().unwrap().schedule.scenario);
        assert_ne!(road(3), road(4));
        assert_eq!(road(1), road(4));
    }

    #[test]
    fn a_sweeps_cases_keep_no_trace_unless_asked_and_a_plain_case_does() {
        assert!(load(SWEEP).unwrap().cases.iter().all(|c| !c.trace));
        let asked = SWEEP.replace("mode = \"simulate\"", "mode = \"simulate\"\ntrace = true");
        assert!(load(&asked).unwrap().cases.iter().all(|c| c.trace));
        let plain = SWEEP.split("[case.sweep]").next().unwrap().to_string();
        assert!(load(&plain).unwrap().cases[0].trace);
    }

    #[test]
    fn bad_sweeps_are_refused_naming_the_key() {
        let bad = |spec: &str| {
            load(&SWEEP.replace(r#"{ range = [3, 5] }"#, spec))
                .unwrap_err()
                .to_string()
        };
        assert!(
            bad("{ range = [5, 3] }").contains("sweep.road.seed"),
            "{}",
            bad("{ range = [5, 3] }")
        );
        assert!(bad("[]").contains("has no values"));
        assert!(bad("7").contains("must be an array"));
        assert!(bad("[1, 1]").contains("a value is repeated"));
        assert!(bad("{ range = [1, 20000] }").contains("at most"));
        // A value the schedule refuses names the key like any override.
        assert!(bad(r#"["x"]"#).contains("road.seed"), "{}", bad(r#"["x"]"#));
    }

    #[test]
    fn a_swept_table_sets_each_key_and_held_out_reaches_every_case() {
        let s = load(
            r#"
[[case]]
name = "ride"
schedule = "SCHEDULES/ride_grade_b_80kmh.toml"
mode = "simulate"
held_out = true
[case.sweep]
"controller" = [{ law = "passive" }, { law = "constant", currents_a = [2.0, 2.0, 2.0, 2.0] }]
"road.seed" = [3]
"#,
        )
        .unwrap();
        let names: Vec<&str> = s.cases.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "ride.controller=passive.seed=3",
                "ride.controller=2.0_constant.seed=3"
            ]
        );
        assert!(s.cases.iter().all(|c| c.held_out));
        let c = &s.cases[1];
        assert_eq!(
            c.sweep,
            [
                ("controller.currents_a".to_string(), "2.0".to_string()),
                ("controller.law".to_string(), "constant".to_string()),
                ("road.seed".to_string(), "3".to_string())
            ]
        );
        let resolved = c.resolve().unwrap().schedule;
        assert_eq!(resolved.controller.name(), "constant");
        assert_eq!(resolved.constant_currents_a, Some([2.0; 4]));
        // Without the key, nothing is held out.
        assert!(load(SWEEP).unwrap().cases.iter().all(|c| !c.held_out));
    }

    #[test]
    fn the_shipped_sweeps_load_with_their_laws() {
        // Every case checked at load (parameter files found, keys and values
        // in bounds): the envelope's CI part and the bounds suite. (The whole
        // envelope, 11520 cases, is listed by the CLI's test `the_envelope`.)
        let schedules = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules");
        let count = |f: &str| Suite::load(&schedules.join(f)).unwrap().cases;
        assert_eq!(count("envelope/ci.toml").len(), 2 * 6 * 5);
        let bounds = count("bounds/suite.toml");
        assert_eq!(bounds.len(), 6 * 3 * 20 + 6 * 20);
        // The what-if dampers reach both the plant and the ECU.
        let half = bounds
            .iter()
            .find(|c| c.name.starts_with("ride_floor_half"))
            .unwrap()
            .resolve()
            .unwrap();
        assert!(half
            .text()
            .contains("plant/params/mr_damper_floor_half.toml"));
        assert!(half
            .text()
            .contains("controller/params/ecu_light_bus_floor_half.toml"));
        let on_off = bounds
            .iter()
            .find(|c| {
                c.sweep
                    .iter()
                    .any(|(k, v)| k == "controller.skyhook.law" && v == "on_off")
            })
            .unwrap();
        let resolved = on_off.resolve().unwrap();
        assert!(resolved.text().contains("on_off"), "{}", resolved.text());
    }
}

//! Suites: named cases, each a schedule with overrides, run options and extra
//! expectations, for `skyloop test`.
//!
//! ```toml
//! name = "regression"
//! [[case]]
//! name = "ride_skyhook"
//! schedule = "../ride_grade_b_80kmh.toml"   # relative to the suite file
//! mode = "lockstep"                           # simulate, lockstep or realtime
//! duration_s = 10.0
//! set = { "controller.law" = "skyhook" }      # any schedule key
//! [[case.expect]]
//! metric = "ride.body_accel_wk_rms_mps2"
//! max = 0.30
//! why = "sky-hook rides better than the passive car (0.33)"
//! ```
//!
//! A case may sweep schedule keys: it then stands for the product of their
//! values, one case each, named from its values (`ride.law=skyhook.seed=3`):
//!
//! ```toml
//! [[case]]
//! name = "ride"
//! schedule = "../ride_grade_b_80kmh.toml"
//! mode = "simulate"
//! [case.sweep]
//! "controller.law" = ["passive", "skyhook", "nnpid"]
//! "road.seed" = { range = [1, 50] }            # first and last, both included
//! ```
//!
//! Keys vary in name order, the last fastest. Cases are numbered from 0 in the
//! order of the paths given, of the cases in each file and of their sweeps, so
//! the same files give the same indices on every machine (`skyloop test --list`).
//!
//! A path given to `skyloop test` is a suite, a schedule (one case, named after
//! it), or a folder of them. Every case is resolved when the suite loads, so a
//! bad key, bound or metric in any case is refused before the first one runs.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use skyloop_core::params::{parse_toml, read_file, Checker, ParamError};

use crate::schedule::expect::{check_all, RawExpect};
use crate::schedule::{Expectation, Mode, Override, RunOptions, Schedule, Transport};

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

/// One case, resolved.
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
    /// The resolved schedule.
    pub resolved: Schedule,
    /// The `[[case]]` it came from, when it is one of a sweep.
    pub base: String,
    /// The swept keys and this case's values, as written (empty outside a sweep).
    pub sweep: Vec<(String, String)>,
}

/// A loaded suite.
#[derive(Debug, Clone)]
pub struct Suite {
    /// Its name.
    pub name: String,
    /// The file.
    pub path: PathBuf,
    /// Its cases, in file order.
    pub cases: Vec<Case>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuite {
    name: Option<String>,
    #[allow(dead_code)]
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
}

/// The most cases one suite may hold.
pub const MAX_CASES: usize = 10_000;

fn flatten(prefix: &str, t: &toml::Table, out: &mut Vec<Override>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        out.push(Override { key, value: v.clone() });
    }
}

/// The values of one swept key: an array, or `{ range = [first, last] }` of integers.
fn sweep_values(c: &Checker, key: &str, spec: &toml::Value) -> Result<Vec<toml::Value>, ParamError> {
    let field = format!("sweep.{key}");
    let values = match spec {
        toml::Value::Array(a) => a.clone(),
        toml::Value::Table(t) => match (t.len(), t.get("range").and_then(|r| r.as_array()).map(|r| r.as_slice())) {
            (1, Some([toml::Value::Integer(a), toml::Value::Integer(b)])) if a <= b && b - a < MAX_CASES as i64 => (*a..=*b).map(toml::Value::Integer).collect(),
            _ => return Err(c.error(&field, "must be `{ range = [first, last] }` with integers, first <= last, at most 10000 apart")),
        },
        _ => return Err(c.error(&field, "must be an array of values or `{ range = [first, last] }`")),
    };
    if values.is_empty() {
        return Err(c.error(&field, "has no values"));
    }
    Ok(values)
}

/// A value as a case name shows it: letters, digits and `_.+-` only.
fn name_part(v: &toml::Value) -> String {
    let text = match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    text.chars().map(|ch| if ch.is_ascii_alphanumeric() || "_.+-".contains(ch) { ch } else { '_' }).collect()
}

/// Every combination of a case's swept values, the last key fastest, each with
/// its name suffix. Outside a sweep, one empty combination.
fn combinations(c: &Checker, sweep: &toml::Table) -> Result<Vec<(String, Vec<(String, toml::Value)>)>, ParamError> {
    let mut keys: Vec<(&String, Vec<toml::Value>)> = Vec::new();
    let mut count = 1usize;
    for (k, spec) in sweep {
        let v = sweep_values(c, k, spec)?;
        count = count.saturating_mul(v.len());
        keys.push((k, v));
    }
    if count > MAX_CASES {
        return Err(c.error("sweep", format!("gives {count} cases, at most {MAX_CASES}")));
    }
    // Each key is named by its last part, unless two keys share it.
    let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    let short: Vec<String> = keys.iter().map(|(k, _)| if keys.iter().filter(|(o, _)| last(o) == last(k)).count() > 1 { k.to_string() } else { last(k) }).collect();
    let mut out = Vec::with_capacity(count);
    for n in 0..count {
        let (mut rest, mut suffix, mut values) = (n, String::new(), Vec::new());
        let mut picked = vec![0usize; keys.len()];
        for i in (0..keys.len()).rev() {
            picked[i] = rest % keys[i].1.len();
            rest /= keys[i].1.len();
        }
        for (i, (k, v)) in keys.iter().enumerate() {
            let value = &v[picked[i]];
            suffix += &format!(".{}={}", short[i], name_part(value));
            values.push((k.to_string(), value.clone()));
        }
        out.push((suffix, values));
    }
    Ok(out)
}

fn mode_of(m: Mode) -> CaseMode {
    match m {
        Mode::Realtime => CaseMode::Realtime,
        Mode::Lockstep => CaseMode::Lockstep,
    }
}

impl Suite {
    /// Loads every suite named by `paths` (suites, schedules, or folders of them).
    pub fn load_all(paths: &[PathBuf]) -> Result<Vec<Suite>, ParamError> {
        let mut suites = Vec::new();
        for p in paths {
            if p.is_dir() {
                let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                    .map_err(|e| ParamError { file: p.clone(), line: None, key: String::new(), problem: format!("cannot read the folder: {e}") })?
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
                let why = if first.path == s.path { "is given twice".to_string() } else { format!("has the name `{}` of {} too", s.name, first.path.display()) };
                return Err(ParamError { file: s.path.clone(), line: None, key: "name".into(), problem: format!("the suite {why}; each suite needs a name of its own") });
            }
        }
        Ok(suites)
    }

    /// Loads one suite file, or a schedule as a suite of one case.
    pub fn load(path: &Path) -> Result<Suite, ParamError> {
        let text = read_file(path)?;
        let table: toml::Table = parse_toml(path, &text)?;
        let stem = crate::names::from_text(&path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default());
        if !table.contains_key("case") {
            let resolved = Schedule::load(path)?;
            let case = Case {
                name: resolved.name.clone(),
                schedule: path.to_path_buf(),
                overrides: Vec::new(),
                mode: mode_of(resolved.run.mode),
                run: resolved.run.clone(),
                expectations: resolved.expectations.clone(),
                base: resolved.name.clone(),
                sweep: Vec::new(),
                resolved,
            };
            return Ok(Suite { name: stem, path: path.to_path_buf(), cases: vec![case] });
        }
        let raw: RawSuite = parse_toml(path, &text)?;
        let c = Checker::with_text(path, &text);
        if raw.case.len() > MAX_CASES {
            return Err(c.error("case", format!("at most {MAX_CASES} cases, got {}", raw.case.len())));
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut cases: Vec<Case> = Vec::new();
        for (k, rc) in raw.case.iter().enumerate() {
            let cc = c.table(&format!("case[{k}]"));
            crate::names::check(&rc.name).map_err(|why| cc.error("name", why))?;
            if cases.iter().any(|o| o.name == rc.name) {
                return Err(cc.error("name", format!("`{}` names two cases", rc.name)));
            }
            let schedule = dir.join(&rc.schedule);
            let mut overrides = Vec::new();
            flatten("", &rc.set, &mut overrides);
            let mode = rc.mode.unwrap_or(CaseMode::Lockstep);
            let run = RunOptions {
                mode: if mode == CaseMode::Realtime { Mode::Realtime } else { Mode::Lockstep },
                transport: rc.transport.unwrap_or_default(),
                can_iface: rc.can_iface.clone().unwrap_or_else(|| RunOptions::default().can_iface),
                duration_s: rc.duration_s,
                lockstep_cpu: None,
                lockstep_silence_s: None,
            };
            if mode == CaseMode::Simulate && run.transport == Transport::Can {
                return Err(cc.error("transport", "a simulate case has no link: use mode = \"lockstep\" for CAN"));
            }
            let own = check_all(&cc, "expect", &rc.expect)?;
            for (suffix, values) in combinations(&cc, &rc.sweep)? {
                let mut overrides = overrides.clone();
                overrides.extend(values.iter().map(|(key, value)| Override { key: key.clone(), value: value.clone() }));
                let resolved = Schedule::resolve(&schedule, &overrides, Some(run.clone()))?.schedule;
                let mut expectations = resolved.expectations.clone();
                expectations.extend(own.iter().cloned());
                let (simulate, realtime, can) = (mode == CaseMode::Simulate, mode == CaseMode::Realtime, run.transport == Transport::Can);
                if let Some(why) = expectations.iter().find_map(|e| crate::schedule::expect::unavailable(e, simulate, realtime, can)) {
                    return Err(cc.error("expect", format!("case `{}` cannot give {why}", rc.name)));
                }
                let sweep = values.iter().map(|(k, v)| (k.clone(), name_part(v))).collect();
                let name = format!("{}{suffix}", rc.name);
                crate::names::check(&name).map_err(|why| cc.error("sweep", format!("a case it gives: {why}")))?;
                if cases.iter().any(|o| o.name == name) {
                    return Err(cc.error("sweep", format!("gives two cases named `{name}`: a value is repeated")));
                }
                if cases.len() >= MAX_CASES {
                    return Err(c.error("case", format!("the sweeps give more than {MAX_CASES} cases")));
                }
                cases.push(Case { name, schedule: schedule.clone(), overrides, mode, run: run.clone(), expectations, resolved, base: rc.name.clone(), sweep });
            }
        }
        if let Some(n) = &raw.name {
            crate::names::check(n).map_err(|why| c.error("name", why))?;
        }
        Ok(Suite { name: raw.name.unwrap_or(stem), path: path.to_path_buf(), cases })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<Suite, ParamError> {
        let dir = std::env::temp_dir().join(format!("skyloop-suite-{}-{:?}", std::process::id(), std::thread::current().id()));
        std::fs::create_dir_all(&dir).unwrap();
        let schedules = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules");
        let path = dir.join("suite.toml");
        std::fs::write(&path, text.replace("SCHEDULES", &schedules.display().to_string())).unwrap();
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
        assert_eq!(names, [
            "ride.law=passive.seed=3", "ride.law=passive.seed=4", "ride.law=passive.seed=5",
            "ride.law=nnpid.seed=3", "ride.law=nnpid.seed=4", "ride.law=nnpid.seed=5",
        ]);
        // Each case's schedule really has its values.
        let c = &s.cases[4];
        assert_eq!(c.resolved.controller.name(), "nnpid");
        assert_eq!(c.sweep, [("controller.law".to_string(), "nnpid".to_string()), ("road.seed".to_string(), "4".to_string())]);
        // The seed reaches the road: two seeds, two roads; one seed, one road under both laws.
        let road = |i: usize| format!("{:?}", s.cases[i].resolved.scenario);
        assert_ne!(road(3), road(4));
        assert_eq!(road(1), road(4));
    }

    #[test]
    fn bad_sweeps_are_refused_naming_the_key() {
        let bad = |spec: &str| load(&SWEEP.replace(r#"{ range = [3, 5] }"#, spec)).unwrap_err().to_string();
        assert!(bad("{ range = [5, 3] }").contains("sweep.road.seed"), "{}", bad("{ range = [5, 3] }"));
        assert!(bad("[]").contains("has no values"));
        assert!(bad("7").contains("must be an array"));
        assert!(bad("[1, 1]").contains("a value is repeated"));
        assert!(bad("{ range = [1, 20000] }").contains("at most"));
        // A value the schedule refuses names the key like any override.
        assert!(bad(r#"["x"]"#).contains("road.seed"), "{}", bad(r#"["x"]"#));
    }
}

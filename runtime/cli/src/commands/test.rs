//! `skyloop test`: runs suites of cases, judges each against its expectations,
//! prints the verdicts, and writes JUnit XML and an HTML report.
//!
//! Simulate and lockstep cases run in parallel up to `--jobs` (those over CAN
//! one at a time, as they share the bus); realtime cases
//! run after them, one at a time with nothing else running, since they measure
//! the machine. Exit status: 0 when every expectation holds, 1 when any fails
//! or a case's run fails, 2 for bad input (found before anything runs), 3 when
//! a signal interrupted the suite (what ran is still judged and reported).
//!
//! For a cluster: `--list` prints every case with its index, `--index N` (or
//! `--index env`, from `SLURM_ARRAY_TASK_ID` or `JOB_COMPLETION_INDEX`) runs
//! case N alone, and every run writes `OUT/manifest.json`, the whole list, so
//! that `skyloop report OUT` can merge the cases' folders and name any missing.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use serde_json::Value;
use skyloop_runtime::closed_loop::{simulate, Trace};
use skyloop_runtime::ride::Ride;
use skyloop_runtime::schedule::Schedule;
use skyloop_runtime::suite::{Case, CaseMode, Suite};
use skyloop_runtime::supervisor::{self, RunRequest};
use skyloop_runtime::verdict::{judge, Verdict};

use super::simulate::write_json;

/// Arguments of `skyloop test`.
#[derive(Debug, Args)]
pub struct TestArgs {
    /// Suites, schedules, or folders of them.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Write JUnit XML here.
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// Write an HTML report into this folder.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Folder for the cases' runs (one folder per suite and case).
    #[arg(long, value_name = "DIR", default_value = "out/test")]
    pub out: PathBuf,
    /// Compare with the summaries stored here by --save-baseline.
    #[arg(long, value_name = "DIR")]
    pub baseline: Option<PathBuf>,
    /// Store each case's summary here, as a baseline for later runs.
    #[arg(long, value_name = "DIR")]
    pub save_baseline: Option<PathBuf>,
    /// Simulate and lockstep cases run at once (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    pub jobs: Option<u64>,
    /// Leave out cases by name (`case` or `suite/case`; repeatable).
    #[arg(long, value_name = "NAME")]
    pub skip: Vec<String>,
    /// Print every case with its index and stop.
    #[arg(long)]
    pub list: bool,
    /// Run case N only; `env` takes N from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX.
    #[arg(long, value_name = "N|env")]
    pub index: Option<String>,
}

/// One case of the run as `manifest.json` lists it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Listed {
    /// Its index, from 0.
    pub index: usize,
    /// Its suite.
    pub suite: String,
    /// Its name.
    pub name: String,
    /// How it runs.
    pub mode: CaseMode,
}

/// The variables cluster engines set to a task's index, in the order read.
pub const INDEX_VARIABLES: [&str; 2] = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"];

/// The case `--index` names, checked against the number of cases.
fn pick_index(given: &str, count: usize) -> Result<usize> {
    let (text, from) = if given == "env" {
        let found = INDEX_VARIABLES.iter().find_map(|v| std::env::var(v).ok().map(|x| (x, *v)));
        found.with_context(|| format!("--index env: none of {} is set", INDEX_VARIABLES.join(", ")))?
    } else {
        (given.to_string(), "--index")
    };
    let n: usize = text.trim().parse().map_err(|_| anyhow::anyhow!("{from}: `{text}` is not a case index (0, 1, 2, ...)"))?;
    if n >= count {
        anyhow::bail!("{from}: index {n} is past the last case: the suites have {count} cases, 0 to {}", count.saturating_sub(1));
    }
    Ok(n)
}

/// What became of one case.
pub struct Outcome {
    /// Its suite.
    pub suite: String,
    /// Its name.
    pub name: String,
    /// How it ran.
    pub mode: CaseMode,
    /// Its folder.
    pub folder: PathBuf,
    /// Its summary, when the run produced one.
    pub summary: Option<Value>,
    /// Why the run itself failed.
    pub error: Option<String>,
    /// Its expectations judged.
    pub verdicts: Vec<Verdict>,
    /// Wall time (s).
    pub wall_s: f64,
    /// A simulate case's trace, for its plots.
    pub trace: Option<Trace>,
    /// The baseline summary it was compared with.
    pub baseline: Option<Value>,
    /// Its index in the run's list.
    pub index: usize,
    /// The `[[case]]` it came from.
    pub base: String,
    /// Its swept keys and values.
    pub sweep: Vec<(String, String)>,
}

impl Outcome {
    /// Every expectation held and the run did not fail.
    pub fn passed(&self) -> bool {
        self.error.is_none() && self.verdicts.iter().all(|v| v.pass)
    }
}

/// Runs the command.
pub fn run(args: &TestArgs) -> Result<ExitCode> {
    let suites = Suite::load_all(&args.paths)?;
    if suites.iter().all(|s| s.cases.is_empty()) {
        let named: Vec<String> = args.paths.iter().map(|p| p.display().to_string()).collect();
        anyhow::bail!("{}: no suite or schedule with a case in it", named.join(", "));
    }
    let all: Vec<(usize, String, Case)> =
        suites.iter().flat_map(|s| s.cases.iter().map(move |c| (s.name.clone(), c.clone()))).enumerate().map(|(i, (s, c))| (i, s, c)).collect();
    if args.list {
        for (i, suite, c) in &all {
            println!("{i}\t{suite}/{}\t{}", c.name, c.mode.name());
        }
        return Ok(ExitCode::SUCCESS);
    }
    for k in &args.skip {
        if !all.iter().any(|(_, s, c)| *k == c.name || *k == format!("{s}/{}", c.name)) {
            anyhow::bail!("--skip {k}: no case of that name");
        }
    }
    let skipped = |s: &str, c: &Case| args.skip.iter().any(|k| *k == c.name || *k == format!("{s}/{}", c.name));
    let cases: Vec<(usize, String, Case)> = match &args.index {
        Some(given) => {
            let n = pick_index(given, all.len())?;
            let (_, s, c) = &all[n];
            if skipped(s, c) {
                anyhow::bail!("--index {n}: case {s}/{} is skipped by --skip", c.name);
            }
            vec![all[n].clone()]
        }
        None => all.iter().filter(|(_, s, c)| !skipped(s, c)).cloned().collect(),
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    let listed: Vec<Listed> = all.iter().filter(|(_, s, c)| !skipped(s, c)).map(|(i, s, c)| Listed { index: *i, suite: s.clone(), name: c.name.clone(), mode: c.mode }).collect();
    write_manifest(&args.out, &listed)?;
    // Ctrl-C or SIGTERM: no case starts after it, the running ones stop through
    // their run control, and what ran is still judged, reported and written.
    skyloop_runtime::rt::handle_stop_signals();
    let started = Instant::now();
    let outcomes = run_cases(&cases, args)?;
    finish(&outcomes, args.junit.as_deref(), args.report.as_deref(), started.elapsed())?;
    if let Some(dir) = &args.save_baseline {
        save_baseline(dir, &outcomes)?;
    }
    let code = verdict_line(&outcomes);
    if skyloop_runtime::rt::stop_requested() {
        println!("interrupted: a signal stopped the suite; the cases it did not finish failed as interrupted");
        return Ok(ExitCode::from(3));
    }
    Ok(code)
}

/// Prints the table and statistics, writes JUnit and the report: the same for
/// `skyloop test` and `skyloop report`.
pub fn finish(outcomes: &[Outcome], junit: Option<&Path>, report: Option<&Path>, elapsed: std::time::Duration) -> Result<()> {
    print_table(outcomes);
    let groups = crate::sweep_stats::groups(outcomes);
    crate::sweep_stats::print(&groups);
    if let Some(path) = junit {
        crate::junit::write(path, outcomes, elapsed)?;
        eprintln!("test: wrote {}", path.display());
    }
    if let Some(dir) = report {
        crate::report::write(dir, outcomes, &groups)?;
        eprintln!("test: wrote {}", dir.join("index.html").display());
    }
    Ok(())
}

/// Prints `verdicts: N passed, M failed` and gives the exit status.
pub fn verdict_line(outcomes: &[Outcome]) -> ExitCode {
    let failed = outcomes.iter().filter(|o| !o.passed()).count();
    println!("verdicts: {} passed, {failed} failed", outcomes.len() - failed);
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// The name of the list every run leaves in its output folder.
pub const MANIFEST: &str = "manifest.json";

/// Writes `OUT/manifest.json`. Every task of an array writes the same list: each
/// writes its own temporary file and renames it, so a reader never sees half.
fn write_manifest(out: &Path, listed: &[Listed]) -> Result<()> {
    let tmp = out.join(format!(".{MANIFEST}.{}", std::process::id()));
    write_json(&tmp, &serde_json::json!({ "cases": listed }))?;
    std::fs::rename(&tmp, out.join(MANIFEST)).with_context(|| format!("{}: cannot write", out.join(MANIFEST).display()))
}

/// Reads a run's list back.
pub fn read_manifest(out: &Path) -> Result<Vec<Listed>> {
    let path = out.join(MANIFEST);
    let text = skyloop_core::params::read_bounded(&path, MAX_RESULT_BYTES, "a manifest")
        .map_err(|e| anyhow::anyhow!("{}: {e} (is {} the --out of a skyloop test run?)", path.display(), out.display()))?;
    let v: Value = serde_json::from_str(&text).with_context(|| format!("{}: not a manifest", path.display()))?;
    let listed: Vec<Listed> = serde_json::from_value(v["cases"].clone()).with_context(|| format!("{}: key `cases`: not a list of cases", path.display()))?;
    // Its names become paths under `out`: the rule for names holds here too.
    for (k, l) in listed.iter().enumerate() {
        for (key, name) in [("suite", &l.suite), ("name", &l.name)] {
            if let Err(why) = skyloop_runtime::names::check(name) {
                anyhow::bail!("{}: key `cases[{k}].{key}`: {why}", path.display());
            }
        }
    }
    Ok(listed)
}

/// A case's outcome read back from its folder under `out`; a folder without
/// its verdicts (a case that never ran, or crashed) is a failure that says so.
pub fn outcome_from_folder(out: &Path, l: &Listed) -> Outcome {
    let folder = out.join(&l.suite).join(&l.name);
    let mut o = Outcome {
        suite: l.suite.clone(),
        name: l.name.clone(),
        mode: l.mode,
        folder: folder.clone(),
        summary: read(&folder.join("summary.json")),
        error: None,
        verdicts: Vec::new(),
        wall_s: 0.0,
        trace: None,
        baseline: None,
        index: l.index,
        base: l.name.clone(),
        sweep: Vec::new(),
    };
    let path = folder.join("verdicts.json");
    if !path.exists() {
        o.error = Some(format!("case {} ({}/{}) left no verdicts in {}: it did not run, or crashed", l.index, l.suite, l.name, folder.display()));
        return o;
    }
    // A record that does not read back whole fails its case: never zero expectations, never a pass.
    let record = match CaseRecord::read(&path) {
        Ok(r) if r.suite != l.suite || r.case != l.name => Err(format!("is the record of {}/{}, not of {}/{}", r.suite, r.case, l.suite, l.name)),
        other => other,
    };
    match record {
        Ok(r) => {
            o.error = r.error;
            o.verdicts = r.verdicts;
            o.wall_s = r.wall_s;
            o.base = r.base;
            o.sweep = r.sweep;
            o.baseline = r.baseline.filter(|b| !b.is_null());
        }
        Err(why) => o.error = Some(format!("{}: {why}", path.display())),
    }
    o
}

/// The most a result file (`verdicts.json`, `summary.json`, a manifest, a
/// baseline) may hold: a few kB each, a manifest some MB at 10 000 cases.
const MAX_RESULT_BYTES: u64 = 64 << 20;

/// `verdicts.json`: what became of one case, written once and read back as
/// the same type.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseRecord {
    /// Its index in the run's list.
    pub index: usize,
    /// Its suite.
    pub suite: String,
    /// Its name.
    pub case: String,
    /// How it ran.
    pub mode: CaseMode,
    /// The `[[case]]` it came from.
    pub base: String,
    /// Its swept keys and values.
    pub sweep: Vec<(String, String)>,
    /// Wall time (s).
    pub wall_s: f64,
    /// Why the run itself failed.
    pub error: Option<String>,
    /// Its expectations judged.
    pub verdicts: Vec<Verdict>,
    /// The baseline summary it was compared with.
    pub baseline: Option<Value>,
}

impl CaseRecord {
    /// Reads `path`; the reason, naming the field, when it is not a whole record.
    pub fn read(path: &Path) -> std::result::Result<CaseRecord, String> {
        let text = skyloop_core::params::read_bounded(path, MAX_RESULT_BYTES, "a case record")?;
        let r: CaseRecord = serde_json::from_str(&text).map_err(|e| format!("not a case record: {e}"))?;
        if !(r.wall_s.is_finite() && (0.0..=1e7).contains(&r.wall_s)) {
            return Err(format!("field `wall_s`: {} is not a wall time in seconds", r.wall_s));
        }
        Ok(r)
    }
}

fn run_cases(cases: &[(usize, String, Case)], args: &TestArgs) -> Result<Vec<Outcome>> {
    let jobs = args.jobs.map(|j| j as usize).unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let bar = super::progress(cases.len() as u64, "cases");
    let slots: Vec<Mutex<Option<Outcome>>> = cases.iter().map(|_| Mutex::new(None)).collect();
    // Cases alone: realtime ones measure the machine, and CAN ones share the
    // bus (two at once would each hear the other's frames).
    let alone = |c: &Case| c.mode == CaseMode::Realtime || c.run.transport == skyloop_runtime::schedule::Transport::Can;
    let parallel: Vec<usize> = (0..cases.len()).filter(|&i| !alone(&cases[i].2)).collect();
    let next = AtomicUsize::new(0);
    // Each worker's lockstep pairs get a CPU of their own, from the last down,
    // so that parallel cases do not stack on the CPU a lone run would take.
    let cpus = skyloop_runtime::rt::allowed_cpus();
    std::thread::scope(|s| {
        for worker in 0..jobs.min(parallel.len()) {
            let cpu = (!cpus.is_empty()).then(|| cpus[cpus.len() - 1 - worker % cpus.len()]);
            let next = &next;
            let (parallel, slots, bar) = (&parallel, &slots, &bar);
            s.spawn(move || loop {
                let n = next.fetch_add(1, Ordering::Relaxed);
                let Some(&i) = parallel.get(n) else { break };
                let mut case = cases[i].2.clone();
                case.run.lockstep_cpu = cpu;
                let o = run_case(cases[i].0, &cases[i].1, &case, args);
                bar.inc(1);
                *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(o);
            });
        }
    });
    // One at a time, nothing else running.
    for (i, (index, suite, case)) in cases.iter().enumerate().filter(|(_, c)| alone(&c.2)) {
        bar.set_message(case.name.clone());
        let o = run_case(*index, suite, case, args);
        bar.inc(1);
        *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(o);
    }
    bar.finish_and_clear();
    Ok(slots.into_iter().filter_map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner())).collect())
}

fn run_case(index: usize, suite: &str, case: &Case, args: &TestArgs) -> Outcome {
    let folder = args.out.join(suite).join(&case.name);
    let started = Instant::now();
    let _ = std::fs::remove_dir_all(&folder);
    let ran = if skyloop_runtime::rt::stop_requested() {
        Err(anyhow::anyhow!("interrupted: a signal stopped the suite before this case ran"))
    } else {
        std::fs::create_dir_all(&folder).map_err(anyhow::Error::from).and_then(|_| execute(case, &folder))
    };
    let (summary, error, trace) = match ran {
        // A run a signal cut short is judged, and fails as interrupted.
        Ok((s, t)) if s["interrupted"] == true => (Some(s), Some("interrupted: a signal stopped the run before its end".to_string()), t),
        Ok((s, t)) => (Some(s), None, t),
        // A failed run may still have left its summary.
        Err(e) => (read(&folder.join("summary.json")), Some(format!("{e:#}")), None),
    };
    let _ = std::fs::create_dir_all(&folder);
    let baseline = args.baseline.as_ref().and_then(|d| read(&d.join(suite).join(format!("{}.json", case.name))));
    let verdicts = summary.as_ref().map(|s| judge(&case.expectations, s, baseline.as_ref())).unwrap_or_default();
    let wall_s = started.elapsed().as_secs_f64();
    let record = CaseRecord {
        index,
        suite: suite.into(),
        case: case.name.clone(),
        mode: case.mode,
        base: case.base.clone(),
        sweep: case.sweep.clone(),
        wall_s,
        error: error.clone(),
        verdicts: verdicts.clone(),
        baseline: baseline.clone(),
    };
    // A record that cannot be written is a case that cannot be judged later: it fails.
    let error = match write_json(&folder.join("verdicts.json"), &record) {
        Ok(()) => error,
        Err(e) => Some(error.map_or_else(|| format!("{e:#}"), |first| format!("{first}; {e:#}"))),
    };
    Outcome {
        suite: suite.into(),
        name: case.name.clone(),
        mode: case.mode,
        folder,
        summary,
        error,
        verdicts,
        wall_s,
        trace,
        baseline,
        index,
        base: case.base.clone(),
        sweep: case.sweep.clone(),
    }
}

fn execute(case: &Case, folder: &Path) -> Result<(Value, Option<Trace>)> {
    match case.mode {
        CaseMode::Simulate => {
            let resolved = Schedule::resolve(&case.schedule, &case.overrides, Some(case.run.clone()))?;
            resolved.write(folder)?;
            let s = &resolved.schedule;
            let trace = simulate(s, s.controller, None);
            let summary = serde_json::json!({
                "schedule": case.schedule.display().to_string(),
                "mode": "simulate",
                "controller": s.controller.name(),
                "duration_s": trace.time_s.len() as f64 * 1e-3,
                "cycles": trace.time_s.len(),
                "failsafe_cycles": trace.failsafe_cycles,
                "ride": Ride::of(&trace, 1e-3),
            });
            write_json(&folder.join("summary.json"), &summary)?;
            Ok((summary, Some(trace)))
        }
        CaseMode::Lockstep | CaseMode::Realtime => {
            let req = RunRequest { schedule: case.schedule.clone(), overrides: case.overrides.clone(), run: Some(case.run.clone()), out: Some(folder.to_path_buf()), live: false };
            let (summary, _) = supervisor::run(&req)?;
            Ok((serde_json::to_value(&summary)?, None))
        }
    }
}

fn read(path: &Path) -> Option<Value> {
    skyloop_core::params::read_bounded(path, MAX_RESULT_BYTES, "a result").ok().and_then(|t| serde_json::from_str(&t).ok())
}

fn save_baseline(dir: &Path, outcomes: &[Outcome]) -> Result<()> {
    for o in outcomes {
        if let Some(s) = &o.summary {
            write_json(&dir.join(&o.suite).join(format!("{}.json", o.name)), s)?;
        }
    }
    eprintln!("test: baseline saved in {}", dir.display());
    Ok(())
}

/// A figure as tables show it.
pub fn shown(v: Option<f64>) -> String {
    match v {
        None => "-".into(),
        Some(x) if x == x.trunc() && x.abs() < 1e9 => format!("{x:.0}"),
        Some(x) if x.abs() >= 100.0 => format!("{x:.1}"),
        Some(x) => format!("{x:.4}"),
    }
}

fn print_table(outcomes: &[Outcome]) {
    for o in outcomes {
        let verdict = if o.passed() { "PASS" } else { "FAIL" };
        println!("{verdict} {}/{} ({}, {:.1} s)  {}", o.suite, o.name, o.mode.name(), o.wall_s, o.folder.display());
        if let Some(e) = &o.error {
            println!("    run failed: {e}");
        }
        for v in &o.verdicts {
            println!(
                "    {:<4} {:<38} {:>12}  {:<34} {}",
                if v.pass { "ok" } else { "FAIL" },
                v.name,
                shown(v.measured),
                v.bound,
                v.failure.as_deref().unwrap_or("")
            );
        }
    }
}

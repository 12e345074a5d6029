//! `skyloop test`: runs suites of cases, judges each against its expectations,
//! prints the verdicts, and writes JUnit XML and an HTML report.
//!
//! Simulate and lockstep cases run in parallel up to `--jobs`; realtime cases
//! run after them, one at a time with nothing else running, since they measure
//! the machine. Exit status: 0 when every expectation holds, 1 when any fails
//! or a case's run fails, 2 for bad input (found before anything runs).

use std::io::IsTerminal;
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
    let mut cases: Vec<(String, Case)> = Vec::new();
    for s in &suites {
        for c in &s.cases {
            let full = format!("{}/{}", s.name, c.name);
            if !args.skip.iter().any(|k| *k == c.name || *k == full) {
                cases.push((s.name.clone(), c.clone()));
            }
        }
    }
    for k in &args.skip {
        if !suites.iter().flat_map(|s| s.cases.iter().map(move |c| (s, c))).any(|(s, c)| *k == c.name || *k == format!("{}/{}", s.name, c.name)) {
            anyhow::bail!("--skip {k}: no case of that name");
        }
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    let started = Instant::now();
    let outcomes = run_cases(&cases, args)?;
    print_table(&outcomes);
    if let Some(dir) = &args.save_baseline {
        save_baseline(dir, &outcomes)?;
    }
    if let Some(path) = &args.junit {
        crate::junit::write(path, &outcomes, started.elapsed())?;
        eprintln!("test: wrote {}", path.display());
    }
    if let Some(dir) = &args.report {
        crate::report::write(dir, &outcomes)?;
        eprintln!("test: wrote {}", dir.join("index.html").display());
    }
    let failed = outcomes.iter().filter(|o| !o.passed()).count();
    println!("verdicts: {} passed, {failed} failed", outcomes.len() - failed);
    Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

fn run_cases(cases: &[(String, Case)], args: &TestArgs) -> Result<Vec<Outcome>> {
    let jobs = args.jobs.map(|j| j as usize).unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let bar = progress(cases.len() as u64);
    let slots: Vec<Mutex<Option<Outcome>>> = cases.iter().map(|_| Mutex::new(None)).collect();
    let parallel: Vec<usize> = (0..cases.len()).filter(|&i| cases[i].1.mode != CaseMode::Realtime).collect();
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..jobs.min(parallel.len()) {
            s.spawn(|| loop {
                let n = next.fetch_add(1, Ordering::Relaxed);
                let Some(&i) = parallel.get(n) else { break };
                let o = run_case(&cases[i].0, &cases[i].1, args);
                bar.inc(1);
                *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(o);
            });
        }
    });
    // Realtime cases measure the machine: one at a time, nothing else running.
    for (i, (suite, case)) in cases.iter().enumerate().filter(|(_, c)| c.1.mode == CaseMode::Realtime) {
        bar.set_message(case.name.clone());
        let o = run_case(suite, case, args);
        bar.inc(1);
        *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(o);
    }
    bar.finish_and_clear();
    Ok(slots.into_iter().filter_map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner())).collect())
}

fn progress(n: u64) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() || std::env::var_os("CI").is_some() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} cases {elapsed} {msg}").unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()));
    bar
}

fn run_case(suite: &str, case: &Case, args: &TestArgs) -> Outcome {
    let folder = args.out.join(suite).join(&case.name);
    let started = Instant::now();
    let _ = std::fs::remove_dir_all(&folder);
    let (summary, error, trace) = match std::fs::create_dir_all(&folder).map_err(anyhow::Error::from).and_then(|_| execute(case, &folder)) {
        Ok((s, t)) => (Some(s), None, t),
        // A failed run may still have left its summary.
        Err(e) => (read(&folder.join("summary.json")), Some(format!("{e:#}")), None),
    };
    let baseline = args.baseline.as_ref().and_then(|d| read(&d.join(suite).join(format!("{}.json", case.name))));
    let verdicts = summary.as_ref().map(|s| judge(&case.expectations, s, baseline.as_ref())).unwrap_or_default();
    let _ = write_json(&folder.join("verdicts.json"), &serde_json::json!({ "case": case.name, "error": error, "verdicts": verdicts }));
    Outcome { suite: suite.into(), name: case.name.clone(), mode: case.mode, folder, summary, error, verdicts, wall_s: started.elapsed().as_secs_f64(), trace, baseline }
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
            let req = RunRequest { schedule: case.schedule.clone(), overrides: case.overrides.clone(), run: case.run.clone(), out: Some(folder.to_path_buf()), live: false };
            let (summary, _) = supervisor::run(&req)?;
            Ok((serde_json::to_value(&summary)?, None))
        }
    }
}

fn read(path: &Path) -> Option<Value> {
    std::fs::read_to_string(path).ok().and_then(|t| serde_json::from_str(&t).ok())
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

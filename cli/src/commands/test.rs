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
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use skyloop_core::numbers::column;
use skyloop_suite::{self as suite, Case, Listed, Listing, OutRoot, Outcome, Runner, Suite};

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

/// The variables cluster engines set to a task's index, in the order read.
pub const INDEX_VARIABLES: [&str; 2] = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"];

/// The case `--index` names, checked against the number of cases.
fn pick_index(given: &str, count: usize) -> Result<usize> {
    let (text, from) = if given == "env" {
        let found = INDEX_VARIABLES
            .iter()
            .find_map(|v| std::env::var(v).ok().map(|x| (x, *v)));
        found.with_context(|| {
            format!("--index env: none of {} is set", INDEX_VARIABLES.join(", "))
        })?
    } else {
        (given.to_string(), "--index")
    };
    let n: usize = text
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("{from}: `{text}` is not a case index (0, 1, 2, ...)"))?;
    if n >= count {
        anyhow::bail!(
            "{from}: index {n} is past the last case: the suites have {count} cases, 0 to {}",
            count.saturating_sub(1)
        );
    }
    Ok(n)
}

/// Runs the command.
pub fn run(args: &TestArgs) -> Result<ExitCode> {
    let suites = Suite::load_all(&args.paths)?;
    if suites.iter().all(|s| s.cases.is_empty()) {
        let named: Vec<String> = args.paths.iter().map(|p| p.display().to_string()).collect();
        anyhow::bail!(
            "{}: no suite or schedule with a case in it",
            named.join(", ")
        );
    }
    let all: Vec<Listing> = suite::listing(&suites);
    if let Some(k) = suite::unknown_skip(&all, &args.skip) {
        anyhow::bail!("--skip {k}: no case of that name");
    }
    let skipped = |s: &str, c: &Case| suite::is_skipped(&args.skip, s, &c.name);
    let cases: Vec<Listing> = match &args.index {
        Some(given) => {
            let n = pick_index(given, all.len())?;
            let (_, s, c) = &all[n];
            if skipped(s, c) {
                anyhow::bail!("--index {n}: case {s}/{} is skipped by --skip", c.name);
            }
            vec![all[n].clone()]
        }
        None => all
            .iter()
            .filter(|(_, s, c)| !skipped(s, c))
            .cloned()
            .collect(),
    };
    if args.list {
        for (i, suite, c) in &cases {
            println!("{i}\t{suite}/{}\t{}", c.name, c.mode.name());
        }
        return Ok(ExitCode::SUCCESS);
    }
    for s in &suites {
        let n = cases.iter().filter(|(_, name, _)| *name == s.name).count();
        if let (Some(d), true) = (&s.description, n > 0) {
            println!("suite {}: {d} ({n} cases)", s.name);
        }
    }
    let out = OutRoot::new(&args.out)?;
    let listed: Vec<Listed> = all
        .iter()
        .filter(|(_, s, c)| !skipped(s, c))
        .map(|(i, s, c)| Listed {
            index: *i,
            suite: s.clone(),
            name: c.name.clone(),
            mode: c.mode,
        })
        .collect();
    suite::write_manifest(&args.out, &listed)?;
    // Ctrl-C or SIGTERM: no case starts after it, the running ones stop through
    // their run control, and what ran is still judged, reported and written.
    skyloop_runtime::rt::handle_stop_signals();
    let started = Instant::now();
    let bar = super::progress(cases.len() as u64, "cases");
    let done = |o: &Outcome| {
        bar.set_message(o.name.clone());
        bar.inc(1);
    };
    let jobs = args.jobs.map(|j| j as usize).unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let outcomes = suite::run_cases(
        &cases,
        &Runner {
            out,
            baseline: args.baseline.as_deref(),
            jobs,
            done: &done,
        },
    );
    bar.finish_and_clear();
    finish(
        &outcomes,
        args.junit.as_deref(),
        args.report.as_deref(),
        started.elapsed(),
    )?;
    if let Some(dir) = &args.save_baseline {
        let n = suite::save_baseline(dir, &outcomes)?;
        eprintln!("test: {n} baselines saved in {}", dir.display());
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
pub fn finish(
    outcomes: &[Outcome],
    junit: Option<&Path>,
    report: Option<&Path>,
    elapsed: std::time::Duration,
) -> Result<()> {
    print_table(outcomes);
    let groups = suite::groups(outcomes);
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
    println!(
        "verdicts: {} passed, {failed} failed",
        outcomes.len() - failed
    );
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

fn print_table(outcomes: &[Outcome]) {
    for o in outcomes {
        let verdict = if o.passed() { "PASS" } else { "FAIL" };
        println!(
            "{verdict} {}/{} ({}, {:.1} s)  {}",
            o.suite,
            o.name,
            o.mode.name(),
            o.wall_s,
            o.folder.display()
        );
        if let Some(e) = &o.error {
            println!("    run failed: {e}");
        }
        if let Some(note) = &o.baseline_note {
            println!("    warning: {note}");
        }
        // What went wrong in the run, under its case (a killed controller, a drop).
        if let Some(reasons) = o
            .summary
            .as_ref()
            .and_then(|s| s["degraded_reasons"].as_array())
        {
            for r in reasons.iter().filter_map(|r| r.as_str()) {
                println!("    degraded: {r}");
            }
        }
        for v in &o.verdicts {
            println!(
                "    {:<4} {:<38} {:>12}  {:<34} {}",
                if v.pass { "ok" } else { "FAIL" },
                v.name,
                column(v.measured),
                v.bound,
                v.failure.as_deref().unwrap_or("")
            );
        }
    }
}

//! `skyloop report DIR`: merges the case folders that `skyloop test --index N
//! --out DIR` left (one per task of a cluster array) into the table, JUnit,
//! HTML report and statistics a single `skyloop test` run gives. The list of
//! cases comes from `DIR/manifest.json`, so a case that never ran or crashed is
//! a failure with its index and name, never missing. Exit status as `skyloop
//! test`: 0 every case passed, 1 any failed or is missing, 2 bad input.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use skyloop_suite::{outcome_from_folder, read_manifest};

use super::test::{finish, verdict_line};

/// Arguments of `skyloop report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The --out folder of the `skyloop test` runs.
    pub dir: PathBuf,
    /// Write JUnit XML here.
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// Write an HTML report into this folder.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
}

/// Runs the command.
pub fn run(args: &ReportArgs) -> Result<ExitCode> {
    let listed = read_manifest(&args.dir)?;
    let outcomes: Vec<_> = listed
        .iter()
        .map(|l| outcome_from_folder(&args.dir, l))
        .collect();
    let elapsed = std::time::Duration::from_secs_f64(outcomes.iter().map(|o| o.wall_s).sum());
    finish(
        &outcomes,
        args.junit.as_deref(),
        args.report.as_deref(),
        elapsed,
    )?;
    Ok(verdict_line(&outcomes))
}

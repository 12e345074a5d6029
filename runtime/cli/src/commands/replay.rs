//! `skyloop replay DIR`: re-runs a run's closed loop offline from its resolved
//! schedule and the decisions its nodes wrote, and says whether the result
//! equals the run's bit for bit (`skyloop_runtime::replay`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use skyloop_runtime::replay;

/// Arguments of `skyloop replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The run folder (from `skyloop run` or a `skyloop test` case).
    pub run: PathBuf,
    /// Where to write the replay's summary.json (default DIR/replay).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Exit status: 0 when the replay equals the run, 1 when it does not (the
/// first difference is printed), 2 when the folder cannot be replayed.
pub fn run(args: &ReplayArgs) -> Result<ExitCode> {
    let summary = replay::replay(&args.run)?;
    let (figures_path, figures) = replay::run_figures(&args.run)?;
    let out = args.out.clone().unwrap_or_else(|| args.run.join("replay"));
    std::fs::create_dir_all(&out).map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", out.display()))?;
    skyloop_runtime::node::write_result(&out.join("summary.json"), &summary)?;
    let differences = replay::compare(&summary, &figures);
    let what = format!("{} cycles, {} controller activations", summary.cycles, summary.activations);
    if differences.is_empty() {
        println!("replay of {}: {what}: equals the run bit for bit (ride, fail-safe cycles, deadline misses of {})", args.run.display(), figures_path.display());
        println!("wrote {}", out.join("summary.json").display());
        return Ok(ExitCode::SUCCESS);
    }
    println!("replay of {}: {what}: DIFFERS from the run", args.run.display());
    for d in differences.iter().take(12) {
        println!("  {d}");
    }
    println!("wrote {}", out.join("summary.json").display());
    Ok(ExitCode::from(1))
}

//! `skyloop export-fmu`: a schedule's car as an FMI 3.0 co-simulation FMU.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use skyloop_car::bundle::{export, LIBRARY_FILE};

/// Arguments of `skyloop export-fmu`.
#[derive(Debug, Args)]
pub struct ExportFmuArgs {
    /// The schedule whose vehicle, dampers, road and manoeuvre the FMU runs.
    pub schedule: PathBuf,
    /// The FMU to write.
    #[arg(long, value_name = "FILE.fmu")]
    pub out: PathBuf,
    /// The car model's library (default: libskyloop_car.so beside the skyloop binary, or in its deps/).
    #[arg(long, value_name = "FILE.so")]
    pub library: Option<PathBuf>,
}

/// The model library beside this executable, where `cargo build` puts both
/// (`cargo test` leaves it in `deps/`).
fn library_beside_exe() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("the skyloop executable's path")?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    let beside = dir.join(LIBRARY_FILE);
    let deps = dir.join("deps").join(LIBRARY_FILE);
    Ok(if !beside.exists() && deps.exists() {
        deps
    } else {
        beside
    })
}

/// Runs the command.
pub fn run(args: &ExportFmuArgs) -> Result<()> {
    let library = match &args.library {
        Some(l) => l.clone(),
        None => library_beside_exe()?,
    };
    export(&args.schedule, &args.out, &library).map_err(anyhow::Error::msg)?;
    eprintln!(
        "export-fmu: wrote {} (FMI 3.0 co-simulation, model identifier skyloop_car)",
        args.out.display()
    );
    Ok(())
}

//! `skyloop export`: a run's recording in a format other tools read. Today
//! ASAM MDF 4 (`--mdf4 FILE`), which measurement tools (CANape, INCA,
//! asammdf) open: one channel group per topic, SI units, a master time
//! channel (`skyloop_io::mdf4`).

use std::path::PathBuf;

use anyhow::{anyhow, Result};
use clap::Args;
use skyloop_io::mcap_read::read_recording;
use skyloop_io::mdf4::{self, ExportError};

/// Arguments of `skyloop export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The run's folder (the `--out` of `skyloop run`), which holds `run.mcap`.
    pub run: PathBuf,
    /// Write ASAM MDF 4 to this file (`.mf4`).
    #[arg(long, value_name = "FILE")]
    pub mdf4: PathBuf,
}

/// Runs the command.
pub fn run(args: &ExportArgs) -> Result<()> {
    let file = args.run.join("run.mcap");
    let bytes = read_recording(&file).map_err(|why| anyhow!(why))?;
    // Whole or not at all, never through a link, never onto a device.
    let mut target =
        skyloop_core::files::NewFile::create(&args.mdf4).map_err(anyhow::Error::msg)?;
    let tmp = target.path().display().to_string();
    let out = target
        .file()
        .try_clone()
        .map_err(|e| anyhow!("{tmp}: cannot write: {e}"))?;
    // `/stimulus`'s tunables by name, in the controller's table order.
    let tunables: Vec<(&str, &str)> = skyloop_controller::tune::TABLE
        .iter()
        .map(|t| (t.name, t.unit))
        .collect();
    let elements = [mdf4::ElementNames {
        topic: skyloop_io::record::topic::STIMULUS,
        field: "tunable",
        names: &tunables,
    }];
    let done =
        mdf4::export(&bytes, std::io::BufWriter::new(out), &elements).map_err(|e| match e {
            ExportError::Write(_) => anyhow!("{}: {e}", args.mdf4.display()),
            ExportError::Read(_) | ExportError::Empty => anyhow!("{}: {e}", file.display()),
        })?;
    target.finish().map_err(anyhow::Error::msg)?;
    if let Some(first) = &done.first_undecoded {
        eprintln!(
            "export: {} messages do not decode, left out; the first: {first}",
            done.undecoded
        );
    }
    if let Some(why) = &done.cut {
        eprintln!(
            "export: {}: the file stops short, messages up to there kept: {why}",
            file.display()
        );
    }
    let groups: Vec<String> = done
        .groups
        .iter()
        .map(|g| {
            format!(
                "{} ({} channels, {} records)",
                g.topic, g.channels, g.records
            )
        })
        .collect();
    eprintln!(
        "export: {} written: {}",
        args.mdf4.display(),
        groups.join(", ")
    );
    Ok(())
}

//! `skyloop bus`: the bus plan of a schedule before anything runs, or the
//! `[can]` part of a schedule drafted from a new ECU's DBC.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use skyloop_io::can::codec::Database;
use skyloop_io::can::plan::{draft, skyloop_config, BusPlan};
use skyloop_schedule::{Override, Schedule};

/// Arguments of `skyloop bus`.
#[derive(Debug, Args)]
pub struct BusArgs {
    /// The schedule whose bus to print: its `[can] dbc`, or skyloop's own link.
    pub schedule: Option<PathBuf>,
    /// Draft the `[can]` part of a schedule from this DBC instead (with --ecu).
    #[arg(
        long,
        value_name = "ECU.dbc",
        requires = "ecu",
        conflicts_with = "schedule"
    )]
    pub draft: Option<PathBuf>,
    /// The DBC node that is the device under test, for --draft.
    #[arg(long, value_name = "NODE")]
    pub ecu: Option<String>,
    /// Set any schedule key, as `skyloop run --set` does.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Override>,
}

/// Runs the command.
pub fn run(args: &BusArgs) -> Result<()> {
    if let Some(dbc) = &args.draft {
        let db = Database::load(dbc)?;
        let text = draft(&db, dbc, args.ecu.as_deref().unwrap_or_default())
            .map_err(|e| anyhow::anyhow!("{}: {}", e.key, e.problem))?;
        print!("{text}");
        return Ok(());
    }
    let Some(path) = &args.schedule else {
        bail!("name a schedule, or draft one: skyloop bus --draft ECU.dbc --ecu NODE");
    };
    let schedule = Schedule::resolve(path, &args.set, None)?.schedule;
    let can = &schedule.can;
    let plan = match &can.bus {
        Some(p) => p.clone(),
        None => {
            let db = Database::parse(
                std::path::Path::new("io/dbc/skyloop.dbc"),
                skyloop_io::can::SKYLOOP_DBC,
            )?;
            let period_ms = schedule.realtime.controller.period_ns as f64 / 1e6;
            BusPlan::resolve_in(&db, &skyloop_config(can.layout.is_fd(), period_ms))
                .map_err(|e| anyhow::anyhow!("skyloop.dbc: {}: {}", e.key, e.problem))
                .context("skyloop's own link")?
        }
    };
    print!("{}", plan.describe(can.bitrate, can.data_bitrate));
    Ok(())
}

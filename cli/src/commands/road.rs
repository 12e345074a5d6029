//! `skyloop road`: the four wheel tracks of an ISO 8608 road at a speed.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use skyloop_plant::road::{Profile, Road, RoadClass, Surface};

use super::{create_csv, within_arg};
use crate::builtin;

/// Arguments of `skyloop road`.
#[derive(Debug, Args)]
pub struct RoadArgs {
    /// ISO 8608 class, A (very good) to H.
    #[arg(long, value_name = "A-H")]
    pub class: String,
    /// Speed (km/h).
    #[arg(long, value_name = "KMH")]
    pub speed_kmh: f64,
    /// Duration (s).
    #[arg(long, value_name = "S")]
    pub duration_s: f64,
    /// Seed of the random profile; the same seed gives the same road.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Vehicle parameter file for wheelbase and track (default: the built-in light bus).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<PathBuf>,
    /// Left-right coherence decay: coherence = exp(-decay * n * track).
    #[arg(long, value_name = "K", default_value_t = 1.0)]
    pub coherence_decay: f64,
    /// Write `t_s,q_fl_m,q_fr_m,q_rl_m,q_rr_m`, one row per 1 ms, to this file.
    #[arg(long, value_name = "OUT")]
    pub csv: PathBuf,
}

/// Runs the command.
pub fn run(args: &RoadArgs) -> Result<()> {
    let Some(class) = RoadClass::parse(&args.class) else {
        bail!("--class: must be one of A to H, got `{}`", args.class);
    };
    let speed_mps = within_arg("--speed-kmh", args.speed_kmh, 0.1, 216.0)? / 3.6;
    let duration_s = within_arg("--duration-s", args.duration_s, 1e-3, 3600.0)?;
    if !args.coherence_decay.is_finite() || args.coherence_decay < 0.0 {
        bail!(
            "--coherence-decay: must be a finite number, zero or more, got {}",
            args.coherence_decay
        );
    }
    let vehicle = builtin::vehicle(args.vehicle.as_deref())?;
    let wheelbase_m = vehicle.wheelbase_m();
    let profile = Profile::iso8608(
        class,
        args.seed,
        -wheelbase_m,
        speed_mps * duration_s + wheelbase_m + 1.0,
        vehicle.front.track_m,
        args.coherence_decay,
    );
    let road = Road {
        surface: Surface::Random(profile),
        wheelbase_m,
    };
    let mut w = create_csv(&args.csv)?;
    let rows = (duration_s * 1e3 + 1e-9).floor() as u64;
    let mut write = || -> std::io::Result<()> {
        writeln!(w, "t_s,q_fl_m,q_fr_m,q_rl_m,q_rr_m")?;
        for k in 0..=rows {
            let t = k as f64 * 1e-3;
            let q = road.heights_m(speed_mps * t);
            writeln!(w, "{t:.3},{:.9},{:.9},{:.9},{:.9}", q[0], q[1], q[2], q[3])?;
        }
        w.flush()
    };
    write().with_context(|| format!("{}: write failed", args.csv.display()))?;
    eprintln!("road: wrote {}", args.csv.display());
    Ok(())
}

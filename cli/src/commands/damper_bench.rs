//! `skyloop damper-bench`: the MR damper on a sine test rig, as in the paper's
//! bench test (30 mm, 0.3 Hz), written as CSV and drawn as force loops.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use skyloop_plant::damper::{BenchSample, MrParams, SineBench};

use super::{create_csv, within_arg};
use crate::plot::{self, Series};

/// The currents of the paper's bench test and of its Figs. 5 and 6 (A).
pub const PAPER_CURRENTS_A: [f64; 8] = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.5, 2.0];

/// Arguments of `skyloop damper-bench`.
#[derive(Debug, Args)]
pub struct DamperBenchArgs {
    /// MR damper parameter file (e.g. plant/params/mr_damper_paper_table1.toml).
    #[arg(long, value_name = "FILE")]
    pub params: PathBuf,
    /// Coil current command for the CSV run (A).
    #[arg(long, value_name = "I", default_value_t = 0.0)]
    pub current_a: f64,
    /// Stroke amplitude (m).
    #[arg(long, value_name = "M", default_value_t = 0.03)]
    pub amplitude_m: f64,
    /// Excitation frequency (Hz).
    #[arg(long, value_name = "HZ", default_value_t = 0.3)]
    pub frequency_hz: f64,
    /// Number of sine cycles.
    #[arg(long, value_name = "N", default_value_t = 3.0)]
    pub cycles: f64,
    /// Internal substeps per 1 ms sample.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub substeps: u32,
    /// Write `t_s,x_m,v_mps,force_n`, one row per 1 ms, to this file.
    #[arg(long, value_name = "OUT")]
    pub csv: Option<PathBuf>,
    /// Draw force-displacement and force-velocity loops for 0 to 2 A (.png or .svg).
    #[arg(long, value_name = "OUT")]
    pub plot: Option<PathBuf>,
}

/// Runs the command.
pub fn run(args: &DamperBenchArgs) -> Result<()> {
    if args.csv.is_none() && args.plot.is_none() {
        bail!("damper-bench: nothing to do; give --csv OUT, --plot OUT.png, or both");
    }
    let params = MrParams::load(&args.params)?;
    let bench = SineBench {
        // A damper rig's stroke, frequencies from a slow quasi-static test to
        // wheel hop and beyond, and a run of at most an hour of samples.
        amplitude_m: within_arg("--amplitude-m", args.amplitude_m, 1e-4, 0.5)?,
        frequency_hz: within_arg("--frequency-hz", args.frequency_hz, 0.01, 100.0)?,
        cycles: within_arg("--cycles", args.cycles, 0.01, 1000.0)?,
        sample_period_s: 1e-3,
        substeps: args.substeps.max(1),
    };
    if !args.current_a.is_finite() || args.current_a < 0.0 || args.current_a > params.current_max_a
    {
        bail!(
            "--current-a: must lie in [0, {}] (current_max_a of {}), got {}",
            params.current_max_a,
            args.params.display(),
            args.current_a
        );
    }
    if let Some(out) = &args.csv {
        let mut w = create_csv(out)?;
        let mut result = writeln!(w, "t_s,x_m,v_mps,force_n");
        bench.run(&params, args.current_a, |s| {
            if result.is_ok() {
                result = writeln!(
                    w,
                    "{:.3},{:.9},{:.9},{:.6}",
                    s.t_s, s.x_m, s.v_mps, s.force_n
                );
            }
        });
        result
            .and_then(|_| w.flush())
            .with_context(|| format!("{}: write failed", out.display()))?;
        eprintln!("damper-bench: wrote {}", out.display());
    }
    if let Some(out) = &args.plot {
        draw_loops(&params, &bench, out)?;
        eprintln!("damper-bench: drew {}", out.display());
    }
    Ok(())
}

/// The last full cycle at each of the paper's currents that the damper can take.
fn draw_loops(params: &MrParams, bench: &SineBench, out: &std::path::Path) -> Result<()> {
    let samples_per_cycle = (1.0 / bench.frequency_hz / bench.sample_period_s).round() as usize;
    let mut displacement = Vec::new();
    let mut velocity = Vec::new();
    for &i in PAPER_CURRENTS_A
        .iter()
        .filter(|&&i| i <= params.current_max_a + 1e-12)
    {
        let mut all: Vec<BenchSample> = Vec::new();
        let at_least_two = SineBench {
            cycles: bench.cycles.max(2.0),
            ..*bench
        };
        at_least_two.run(params, i, |s| all.push(s));
        let last = &all[all.len().saturating_sub(samples_per_cycle + 1)..];
        let label = format!("{i:.1} A");
        displacement.push(Series {
            label: label.clone(),
            points: last.iter().map(|s| (s.x_m * 1e3, s.force_n)).collect(),
        });
        velocity.push(Series {
            label,
            points: last.iter().map(|s| (s.v_mps, s.force_n)).collect(),
        });
    }
    let title = format!(
        "MR damper, {:.0} mm, {} Hz sine",
        bench.amplitude_m * 1e3,
        bench.frequency_hz
    );
    plot::two_panels(
        out,
        &title,
        plot::Panel {
            title: "force against displacement",
            x_label: "displacement (mm)",
            y_label: "force (N)",
            series: &displacement,
            ..Default::default()
        },
        plot::Panel {
            title: "force against velocity",
            x_label: "velocity (m/s)",
            y_label: "force (N)",
            series: &velocity,
            ..Default::default()
        },
    )
}

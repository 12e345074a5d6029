//! `skyloop compare`: passive, sky-hook and NN-PID on the same schedule and seed,
//! one table with the change against passive, and the paper's plots: PSDs of
//! vertical, pitch and roll acceleration (its Fig. 13) and roll angle and yaw
//! rate against time (its Fig. 14).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use serde::Serialize;

use skyloop_suite::write_json;

use skyloop_runtime::closed_loop::SimSummary;

use super::simulate::run_one;
use crate::figures::Histories;
use skyloop_plant::manoeuvre::Manoeuvre;
use skyloop_runtime::closed_loop::Trace;
use skyloop_runtime::ride::StepResponse;
use skyloop_schedule::{ControllerKind, Schedule};

/// Arguments of `skyloop compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The schedule.
    pub schedule: PathBuf,
    /// Output folder (default out/compare/<schedule name>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

#[derive(Serialize)]
struct Comparison<'a> {
    schedule: String,
    runs: Vec<&'a SimSummary>,
}

const KINDS: [ControllerKind; 3] = [
    ControllerKind::Passive,
    ControllerKind::Skyhook,
    ControllerKind::NnPid,
];

/// Runs the command.
pub fn run(args: &CompareArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/compare").join(&schedule.name));
    let runs: Vec<(SimSummary, Trace)> = KINDS
        .iter()
        .map(|&k| run_one(&schedule, k))
        .collect::<Result<_>>()?;
    print_table(&schedule, &runs);
    write_json(
        &out.join("compare.json"),
        &Comparison {
            schedule: schedule.path.display().to_string(),
            runs: runs.iter().map(|r| &r.0).collect(),
        },
    )?;
    for (summary, _) in &runs {
        write_json(&out.join(summary.controller).join("summary.json"), summary)?;
    }
    draw_psd(&runs, &out.join("psd.png"), &schedule.name)?;
    draw_time(&runs, &out.join("roll_yaw.png"), &schedule.name)?;
    eprintln!("compare: wrote {}", out.display());
    Ok(())
}

fn print_table(schedule: &Schedule, runs: &[(SimSummary, Trace)]) {
    println!(
        "{} ({} s, seed {})",
        schedule.name, schedule.duration_s, schedule.seed
    );
    println!(
        "{:<26} {:>12} {:>12} {:>9} {:>12} {:>9}",
        "figure", "passive", "skyhook", "change", "nnpid", "change"
    );
    let base = runs[0].0.ride.unwrap_or_default().named();
    let sky = runs[1].0.ride.unwrap_or_default().named();
    let nn = runs[2].0.ride.unwrap_or_default().named();
    for i in 0..base.len() {
        let pct = |v: f64| {
            if base[i].1 != 0.0 {
                100.0 * (v / base[i].1 - 1.0)
            } else {
                0.0
            }
        };
        println!(
            "{:<26} {:>12.5} {:>12.5} {:>8.1}% {:>12.5} {:>8.1}%",
            base[i].0,
            base[i].1,
            sky[i].1,
            pct(sky[i].1),
            nn[i].1,
            pct(nn[i].1)
        );
    }
    if let Manoeuvre::StepSteer {
        start_s, ramp_s, ..
    } = schedule.scenario.manoeuvre
    {
        let half = start_s + 0.5 * ramp_s;
        let steps: Vec<Option<StepResponse>> = runs
            .iter()
            .map(|(_, t)| StepResponse::of(&t.time_s, &t.yaw_rate_radps, half))
            .collect();
        if let [Some(p), Some(s), Some(n)] = steps[..] {
            let rows = [
                (
                    "yaw_rate_overshoot",
                    p.yaw_rate_overshoot,
                    s.yaw_rate_overshoot,
                    n.yaw_rate_overshoot,
                ),
                (
                    "yaw_rate_response_time_s",
                    p.yaw_rate_response_time_s,
                    s.yaw_rate_response_time_s,
                    n.yaw_rate_response_time_s,
                ),
                (
                    "yaw_rate_peak_time_s",
                    p.yaw_rate_peak_time_s,
                    s.yaw_rate_peak_time_s,
                    n.yaw_rate_peak_time_s,
                ),
            ];
            for (name, p, s, n) in rows {
                let pct = |v: f64| if p != 0.0 { 100.0 * (v / p - 1.0) } else { 0.0 };
                println!(
                    "{:<26} {:>12.5} {:>12.5} {:>8.1}% {:>12.5} {:>8.1}%",
                    name,
                    p,
                    s,
                    pct(s),
                    n,
                    pct(n)
                );
            }
        }
    }
    println!(
        "{:<26} {:>12} {:>12} {:>9} {:>12}",
        "failsafe_cycles",
        runs[0].0.failsafe_cycles,
        runs[1].0.failsafe_cycles,
        "",
        runs[2].0.failsafe_cycles
    );
}

fn histories(runs: &[(SimSummary, Trace)]) -> Vec<Histories<'_>> {
    runs.iter()
        .map(|(s, t)| Histories::of_trace(s.controller, t))
        .collect()
}

fn draw_psd(runs: &[(SimSummary, Trace)], out: &std::path::Path, name: &str) -> Result<()> {
    crate::figures::draw_psd(&histories(runs), 1e-3, out, name)
}

fn draw_time(runs: &[(SimSummary, Trace)], out: &std::path::Path, name: &str) -> Result<()> {
    crate::figures::draw_roll_yaw(&histories(runs), out, name)
}

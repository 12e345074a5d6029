//! Lockstep throughput: one two-process run's phases and recording, as
//! `skyloop run --mode lockstep` makes it, and the one-process loop's speed.

use std::process::Command;
use std::time::Instant;

use super::{fail, Result};
use skyloop_schedule::Schedule;

/// One lockstep run's figures, read from its summary.
pub struct LockstepRun {
    /// The loop, first cycle to last (s).
    pub loop_s: f64,
    /// The whole run (s).
    pub wall_s: f64,
    /// Start-up beyond the planned lead (ms).
    pub startup_ms: f64,
    /// From the last cycle to the summary (ms).
    pub shutdown_ms: f64,
    /// The recording's size (B).
    pub bytes: f64,
}

/// A lockstep run of `schedule` with recording `variant` (`--set` overrides), as users run it.
pub fn lockstep_run(
    schedule: &std::path::Path,
    out: &std::path::Path,
    variant: &[&str],
) -> Result<LockstepRun> {
    let mut cmd = Command::new(
        std::env::current_exe().map_err(|e| fail!("cannot find skyloop itself: {e}"))?,
    );
    cmd.arg("run")
        .arg(schedule)
        .args(["--mode", "lockstep", "--out"])
        .arg(out);
    for v in variant {
        cmd.args(["--set", v]);
    }
    let o = cmd
        .output()
        .map_err(|e| fail!("cannot start skyloop run: {e}"))?;
    if !o.status.success() {
        return Err(fail!(
            "the lockstep run failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let s = super::run_json(out, "summary.json")?;
    let f = |k: &str| s["phases"][k].as_f64().unwrap_or(f64::NAN);
    Ok(LockstepRun {
        loop_s: f("loop_s"),
        wall_s: f("wall_s"),
        startup_ms: f("startup_ms"),
        shutdown_ms: f("shutdown_ms"),
        bytes: s["recording"]["bytes"].as_f64().unwrap_or(0.0),
    })
}

/// Simulated seconds per wall second of the one-process loop (`simulate`) on `schedule`.
pub fn one_process_speed(schedule: &Schedule) -> Result<f64> {
    let started = Instant::now();
    let _ = skyloop_runtime::closed_loop::simulate(schedule, schedule.controller, None)?;
    Ok(schedule.duration_s / started.elapsed().as_secs_f64())
}

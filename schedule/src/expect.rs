//! `[[expect]]`: what must hold of a run, each entry one check on one figure of
//! its summary, by dotted path (`timing.wake_latency_us.p99`).
//!
//! A path no run can produce is refused when the schedule loads, not at the end
//! of a long run. The paths a run can produce are listed in [`metric_paths`]; a
//! test checks that every one of them is in a real run's `summary.json`.

use serde::{Deserialize, Serialize};
use skyloop_core::params::{echo, Checker, ParamError};

use super::limits::MAX_ENTRIES;

/// The figures of a timing histogram in a summary.
pub const QUANTILES: [&str; 7] = ["count", "mean", "p50", "p90", "p99", "p999", "max"];

/// Histograms of a run's summary.
pub const HISTOGRAMS: [&str; 7] = [
    "timing.wake_latency_us",
    "timing.controller_wake_latency_us",
    "timing.e2e_latency_us",
    "timing.exec_us.plant",
    "timing.exec_us.controller",
    "timing.command_age_cycles",
    "floor.wake_latency_us",
];

/// Plain figures of a summary.
pub const SCALARS: [&str; 18] = [
    "duration_s",
    "cycles",
    "failsafe_cycles",
    "plant_failsafe_cycles",
    "degraded",
    "timing.cycles",
    "timing.overruns",
    "timing.deadline_misses",
    "timing.controller_skipped_periods",
    "timing.unmatched_commands",
    "recording.records",
    "recording.dropped",
    "recording.take_ups_unrecorded",
    "can.link_errors",
    "can.bus_load",
    "can.frames_recorded",
    "can.frames_dropped",
    "floor.duration_s",
];

/// Each end's link counters (`can.plant.stale`, `can.controller.lost`, ...).
pub const LINK_COUNTERS: [&str; 9] = [
    "ok",
    "corrupt",
    "repeated",
    "lost",
    "stale",
    "unmatched",
    "timeouts",
    "refused",
    "send_errors",
];

/// The ride figures' names, as summaries write them under `ride.`: the
/// fields of skyloop-runtime's `Ride`, in the order of its `named` (a test
/// there checks that they agree). Expectations name them as `ride.NAME`.
pub const RIDE_FIGURES: [&str; 8] = [
    "body_accel_wk_rms_mps2",
    "body_accel_rms_mps2",
    "pitch_accel_rms_radps2",
    "roll_accel_rms_radps2",
    "roll_angle_peak_rad",
    "yaw_rate_peak_radps",
    "tire_load_rms_n",
    "suspension_travel_max_m",
];

/// Every metric path some run's summary holds (`simulate` has ride figures and
/// fail-safe cycles only; `can.*` needs `transport = "can"`; `floor.*` a realtime run).
pub fn metric_paths() -> Vec<String> {
    let mut v: Vec<String> = SCALARS.iter().map(|s| s.to_string()).collect();
    v.extend(RIDE_FIGURES.iter().map(|r| format!("ride.{r}")));
    for side in ["plant", "controller"] {
        v.extend(LINK_COUNTERS.iter().map(|k| format!("can.{side}.{k}")));
    }
    for h in HISTOGRAMS {
        v.extend(QUANTILES.iter().map(|q| format!("{h}.{q}")));
    }
    v
}

/// Why a run of `mode` over `transport` cannot give `metric` (or a bound
/// relative to the floor), if it cannot: such an expectation would always fail.
pub fn unavailable(e: &Expectation, simulate: bool, realtime: bool, can: bool) -> Option<String> {
    let m = e.metric.as_str();
    if simulate
        && !(m.starts_with("ride.") || ["duration_s", "cycles", "failsafe_cycles"].contains(&m))
    {
        return Some(format!("`{m}`: a simulate case gives ride figures, duration_s, cycles and failsafe_cycles only"));
    }
    if (m.starts_with("floor.") || e.max_vs_floor.is_some()) && !realtime {
        return Some(format!(
            "`{}`: the floor is measured by realtime runs only",
            e.name
        ));
    }
    if m.starts_with("can.") && !can {
        return Some(format!("`{m}`: needs transport = \"can\""));
    }
    None
}

/// One checked expectation.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectation {
    /// Its name in reports (the metric when none was given).
    pub name: String,
    /// The dotted path of the figure.
    pub metric: String,
    /// The figure must be at most this.
    pub max: Option<f64>,
    /// The figure must be at least this.
    pub min: Option<f64>,
    /// At most this many times the same figure of the stored baseline.
    pub max_vs_baseline: Option<f64>,
    /// At most this many times the same quantile of the floor measured in the run.
    pub max_vs_floor: Option<f64>,
    /// Why it must hold, for people reading the report.
    pub why: Option<String>,
}

/// An `[[expect]]` entry as written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawExpect {
    metric: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_vs_baseline: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_vs_floor: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    why: Option<String>,
}

impl RawExpect {
    fn check(&self, c: &Checker<'_>) -> Result<Expectation, ParamError> {
        let paths = metric_paths();
        if !paths.contains(&self.metric) {
            let near = paths
                .iter()
                .filter(|p| p.split('.').next() == self.metric.split('.').next())
                .take(6)
                .cloned()
                .collect::<Vec<_>>();
            let hint = if near.is_empty() {
                "see `skyloop test --metrics`".to_string()
            } else {
                format!("for example {}", near.join(", "))
            };
            return Err(c.error(
                "metric",
                format!(
                    "`{}` is no figure of a run's summary; {hint}",
                    echo(&self.metric)
                ),
            ));
        }
        let bound =
            |key: &str, v: Option<f64>, lo: f64| v.map(|x| c.within(key, x, lo, 1e15)).transpose();
        let e = Expectation {
            name: self.name.clone().unwrap_or_else(|| self.metric.clone()),
            metric: self.metric.clone(),
            max: bound("max", self.max, -1e15)?,
            min: bound("min", self.min, -1e15)?,
            max_vs_baseline: bound("max_vs_baseline", self.max_vs_baseline, 0.0)?,
            max_vs_floor: bound("max_vs_floor", self.max_vs_floor, 0.0)?,
            why: self.why.clone(),
        };
        if e.max.is_none()
            && e.min.is_none()
            && e.max_vs_baseline.is_none()
            && e.max_vs_floor.is_none()
        {
            return Err(c.error(
                "metric",
                "needs a bound: max, min, max_vs_baseline or max_vs_floor",
            ));
        }
        if e.max_vs_floor.is_some()
            && !(e.metric.starts_with("timing.wake_latency_us.")
                || e.metric.starts_with("timing.controller_wake_latency_us."))
        {
            return Err(c.error("max_vs_floor", "compares a wake-up latency with the floor: use it on timing.wake_latency_us.* or timing.controller_wake_latency_us.*"));
        }
        Ok(e)
    }
}

/// Checks the `[[expect]]` entries under `table` (`expect`, or `case[2].expect` in a suite).
pub fn check_all(
    c: &Checker<'_>,
    table: &str,
    raw: &[RawExpect],
) -> Result<Vec<Expectation>, ParamError> {
    if raw.len() > MAX_ENTRIES {
        return Err(c.error(
            table,
            format!("at most {MAX_ENTRIES} entries, got {}", raw.len()),
        ));
    }
    raw.iter()
        .enumerate()
        .map(|(k, e)| e.check(&c.table(&format!("{table}[{k}]"))))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_unique_and_name_the_floor_and_the_ride() {
        let p = metric_paths();
        let mut sorted = p.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), p.len());
        assert!(p.contains(&"timing.wake_latency_us.p99".to_string()));
        assert!(p.contains(&"floor.wake_latency_us.p99".to_string()));
        assert!(p.contains(&"ride.body_accel_wk_rms_mps2".to_string()));
        assert!(!p.contains(&"timing.wake_latncy_us.p99".to_string()));
    }
}

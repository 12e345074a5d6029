//! `[[expect]]`: what must hold of a run, each entry one check on one figure of
//! its summary, by dotted path (`timing.wake_latency_us.p99`).
//!
//! `max` and `min` are numbers or expressions over figures of the same summary
//! (see [`bound_expr`]).
//!
//! A path no run can produce is refused when the schedule loads, not at the end
//! of a long run. The paths a run can produce are listed in [`metric_paths`]; a
//! test checks that every one of them is in a real run's `summary.json`.

use serde::{Deserialize, Serialize};
use skyloop_core::params::{echo, Checker, ParamError};

use super::bound_expr::{self, Expr, ParseError};
use super::limits::MAX_ENTRIES;

/// The figures of a timing histogram in a summary.
pub const QUANTILES: [&str; 7] = ["count", "mean", "p50", "p90", "p99", "p999", "max"];

/// Histograms of a run's summary.
pub const HISTOGRAMS: [&str; 9] = [
    "timing.wake_latency_us",
    "timing.controller_wake_latency_us",
    "timing.e2e_latency_us",
    "timing.frame_latency_us",
    "timing.unexplained_us",
    "timing.exec_us.plant",
    "timing.exec_us.controller",
    "timing.command_age_cycles",
    "floor.wake_latency_us",
];

/// Plain figures of a summary.
pub const SCALARS: [&str; 21] = [
    "duration_s",
    "cycles",
    "failsafe_cycles",
    "plant_failsafe_cycles",
    "degraded",
    "timing.cycles",
    "timing.plant_period_us",
    "timing.controller_period_us",
    "timing.controller_phase_us",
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

/// What a deadline miss is put down to, as `timing.misses_by_cause.CAUSE` counts it.
pub const MISS_CAUSES: [&str; 7] = [
    "plant_wake",
    "controller_wake",
    "controller_exec",
    "link",
    "peer_stopped",
    "injected",
    "unexplained",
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
    v.extend(
        MISS_CAUSES
            .iter()
            .map(|c| format!("timing.misses_by_cause.{c}")),
    );
    v.extend(RIDE_FIGURES.iter().map(|r| format!("ride.{r}")));
    for side in ["plant", "controller"] {
        v.extend(LINK_COUNTERS.iter().map(|k| format!("can.{side}.{k}")));
    }
    for h in HISTOGRAMS {
        v.extend(QUANTILES.iter().map(|q| format!("{h}.{q}")));
    }
    v
}

/// Why a run of `mode` over `transport` cannot give `metric`, a figure its
/// `max` or `min` names, or a bound relative to the floor, if it cannot: such
/// an expectation would always fail.
pub fn unavailable(e: &Expectation, simulate: bool, realtime: bool, can: bool) -> Option<String> {
    if let Some(why) = path_unavailable(&e.metric, simulate, realtime, can) {
        return Some(why);
    }
    if e.max_vs_floor.is_some() && !realtime {
        return Some(format!(
            "`{}`: the floor is measured by realtime runs only",
            e.name
        ));
    }
    [("max", &e.max), ("min", &e.min)]
        .into_iter()
        .flat_map(|(key, b)| {
            b.iter()
                .flat_map(move |b| b.figures().into_iter().map(move |p| (key, p)))
        })
        .find_map(|(key, p)| {
            path_unavailable(p, simulate, realtime, can)
                .map(|why| format!("{why} (named by the {key} of `{}`)", e.name))
        })
}

fn path_unavailable(m: &str, simulate: bool, realtime: bool, can: bool) -> Option<String> {
    if simulate
        && !(m.starts_with("ride.") || ["duration_s", "cycles", "failsafe_cycles"].contains(&m))
    {
        return Some(format!("`{m}`: a simulate case gives ride figures, duration_s, cycles and failsafe_cycles only"));
    }
    if m.starts_with("floor.") && !realtime {
        return Some(format!(
            "`{m}`: the floor is measured by realtime runs only"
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
    /// The figure must be at most this (a plain number is an [`Expr::Number`]).
    pub max: Option<Expr>,
    /// The figure must be at least this.
    pub min: Option<Expr>,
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
    max: Option<RawBound>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    min: Option<RawBound>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_vs_baseline: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_vs_floor: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    why: Option<String>,
}

/// `max` or `min` as written: a number, or a string holding an expression.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "a number, or a string holding an expression over figures"
)]
enum RawBound {
    Number(f64),
    Expr(String),
}

/// `path` is no figure, with paths of the same section to choose from.
fn no_figure(path: &str, paths: &[String]) -> String {
    let near = paths
        .iter()
        .filter(|p| p.split('.').next() == path.split('.').next())
        .take(6)
        .cloned()
        .collect::<Vec<_>>();
    let hint = if near.is_empty() {
        "see `skyloop test --metrics`".to_string()
    } else {
        format!("for example {}", near.join(", "))
    };
    format!("`{}` is no figure of a run's summary; {hint}", echo(path))
}

impl RawExpect {
    fn check(&self, c: &Checker<'_>) -> Result<Expectation, ParamError> {
        let paths = metric_paths();
        if !paths.contains(&self.metric) {
            return Err(c.error("metric", no_figure(&self.metric, &paths)));
        }
        let bound =
            |key: &str, v: Option<f64>, lo: f64| v.map(|x| c.within(key, x, lo, 1e15)).transpose();
        let expr = |key: &str, b: &Option<RawBound>| match b {
            None => Ok(None),
            Some(RawBound::Number(x)) => Ok(Some(Expr::Number(c.within(key, *x, -1e15, 1e15)?))),
            Some(RawBound::Expr(text)) => bound_expr::parse(text, &paths).map(Some).map_err(|e| {
                let (at, problem) = match e {
                    ParseError::Unknown { path, at } => (at, no_figure(&path, &paths)),
                    ParseError::Syntax { problem, at } => (at, problem),
                };
                c.error(
                    key,
                    format!("`{}`: at character {at}, {problem}", echo(text)),
                )
            }),
        };
        let e = Expectation {
            name: self.name.clone().unwrap_or_else(|| self.metric.clone()),
            metric: self.metric.clone(),
            max: expr("max", &self.max)?,
            min: expr("min", &self.min)?,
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

    fn checked(entry: &str) -> Result<Expectation, String> {
        let raw: RawExpect = toml::from_str(entry).map_err(|e| e.to_string())?;
        raw.check(&Checker::new(std::path::Path::new("x.toml")).table("expect[0]"))
            .map_err(|e| e.to_string())
    }

    #[test]
    fn paths_name_the_phase_the_new_histograms_and_each_miss_cause() {
        let p = metric_paths();
        for path in [
            "timing.controller_phase_us",
            "timing.frame_latency_us.p99",
            "timing.unexplained_us.max",
            "timing.misses_by_cause.peer_stopped",
        ] {
            assert!(p.contains(&path.to_string()), "{path}");
        }
    }

    #[test]
    fn a_bound_is_a_number_or_an_expression_checked_at_load() {
        let e = checked(
            "metric = \"timing.e2e_latency_us.p99\"\nmax = \"timing.controller_phase_us + 2 * floor.wake_latency_us.p99\"\nmin = 0",
        )
        .unwrap();
        assert_eq!(
            e.max.unwrap().to_string(),
            "timing.controller_phase_us + 2 x floor.wake_latency_us.p99"
        );
        assert_eq!(e.min, Some(Expr::Number(0.0)));

        let err = checked("metric = \"cycles\"\nmax = \"cycles + timing.wake_latncy_us.p99\"")
            .unwrap_err();
        assert!(
            err.contains("key `expect[0].max`")
                && err.contains("at character 10, `timing.wake_latncy_us.p99` is no figure"),
            "{err}"
        );
        let err = checked("metric = \"cycles\"\nmin = \"cycles * (2 +\"").unwrap_err();
        assert!(
            err.contains(
                "key `expect[0].min`: `cycles * (2 +`: at character 14, expected a number"
            ),
            "{err}"
        );
        let err = checked(
            "metric = \"timing.e2e_latency_us.p99\"\nmax = \"timing.e2e_latency_us.p99 + * 2\"",
        )
        .unwrap_err();
        assert!(err.ends_with("key `expect[0].max`: `timing.e2e_latency_us.p99 + * 2`: at character 29, expected a number, a figure or `(`, found `*`"), "{err}");
        let err = checked("metric = \"cycles\"\nmax = true").unwrap_err();
        assert!(
            err.contains("a number, or a string holding an expression"),
            "{err}"
        );
    }

    #[test]
    fn a_figure_an_expression_names_must_be_one_the_mode_gives() {
        let e = checked(
            "metric = \"timing.e2e_latency_us.p99\"\nmax = \"100 + floor.wake_latency_us.p99\"",
        )
        .unwrap();
        let why = unavailable(&e, false, false, false).unwrap();
        assert!(
            why.contains(
                "`floor.wake_latency_us.p99`: the floor is measured by realtime runs only"
            ) && why.contains("max of `timing.e2e_latency_us.p99`"),
            "{why}"
        );
        assert_eq!(unavailable(&e, false, true, false), None);
        let e = checked("metric = \"cycles\"\nmin = \"can.plant.ok\"").unwrap();
        assert!(unavailable(&e, false, true, false)
            .unwrap()
            .contains("transport = \"can\""));
        assert_eq!(unavailable(&e, false, true, true), None);
        let e = checked("metric = \"cycles\"\nmax = \"timing.cycles\"").unwrap();
        assert!(unavailable(&e, true, false, false)
            .unwrap()
            .contains("a simulate case gives"));
    }
}

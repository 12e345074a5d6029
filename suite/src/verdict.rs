//! Verdicts: a run's summary against its schedule's expectations.

use serde::Serialize;
use serde_json::Value;

use skyloop_schedule::bound_expr::Expr;
use skyloop_schedule::Expectation;

/// One expectation judged.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Verdict {
    /// The expectation's name.
    pub name: String,
    /// The figure's dotted path.
    pub metric: String,
    /// The figure measured, if the run has it.
    pub measured: Option<f64>,
    /// The bound, as people read it (`<= 25`, `<= 1.3 x floor 21.0 = 27.3`,
    /// `<= timing.controller_phase_us 200.00 + 2 x floor.wake_latency_us.p99 31.200 = 262.40`).
    pub bound: String,
    /// It holds.
    pub pass: bool,
    /// Why it failed, when it did.
    pub failure: Option<String>,
    /// Why it must hold.
    pub why: Option<String>,
}

/// The number at dotted `path` of a summary (`true`/`false` read as 1/0).
pub fn figure(summary: &Value, path: &str) -> Option<f64> {
    let mut v = summary;
    for part in path.split('.') {
        v = v.get(part)?;
    }
    match v {
        Value::Bool(b) => Some(*b as u8 as f64),
        other => other.as_f64(),
    }
}

/// What `max_vs_baseline` compares with.
#[derive(Debug, Clone, Copy)]
pub enum Against<'a> {
    /// No baseline folder was given.
    Nothing,
    /// One was given, but this case's file cannot be used: why, naming it.
    Unusable(&'a str),
    /// The baseline's summary.
    Baseline(&'a Value),
}

/// Judges every expectation on `summary`, with `baseline` for `max_vs_baseline`.
pub fn judge(expectations: &[Expectation], summary: &Value, baseline: Against<'_>) -> Vec<Verdict> {
    expectations
        .iter()
        .map(|e| judge_one(e, summary, baseline))
        .collect()
}

#[derive(Default)]
struct Judged {
    bounds: Vec<String>,
    failures: Vec<String>,
}

impl Judged {
    fn check(&mut self, measured: f64, ok: bool, bound: String) {
        if !ok {
            self.failures
                .push(format!("{} is not {bound}", shown(Some(measured))));
        }
        self.bounds.push(bound);
    }

    fn cannot(&mut self, bound: String, why: &str) {
        self.bounds.push(bound);
        self.failures.push(why.to_string());
    }

    /// `max` or `min` (`cmp` is `<=` or `>=`): a number prints as itself, an
    /// expression with each figure's value and its sum. A figure the bound needs
    /// and the summary lacks fails it, naming the figure: a bound that cannot be
    /// worked out never holds.
    fn bound(&mut self, measured: f64, bound: &Expr, cmp: &str, summary: &Value) {
        let (value, text) = match bound {
            Expr::Number(x) => (*x, format!("{cmp} {x}")),
            _ => match bound.evaluate(&|p| figure(summary, p)) {
                Ok(b) => (
                    b.value,
                    format!("{cmp} {} = {}", b.shown, shown(Some(b.value))),
                ),
                Err(missing) => {
                    let (noun, verb) = if missing.len() == 1 {
                        ("figure", "is")
                    } else {
                        ("figures", "are")
                    };
                    let why = format!(
                        "the bound's {noun} {} {verb} not in this run's summary",
                        missing.join(", ")
                    );
                    return self.cannot(format!("{cmp} {bound}"), &why);
                }
            },
        };
        let ok = if cmp == "<=" {
            measured <= value
        } else {
            measured >= value
        };
        self.check(measured, ok, text);
    }
}

fn judge_one(e: &Expectation, summary: &Value, baseline: Against<'_>) -> Verdict {
    let measured = figure(summary, &e.metric);
    let mut j = Judged::default();
    match measured {
        Some(m) => {
            if let Some(max) = &e.max {
                j.bound(m, max, "<=", summary);
            }
            if let Some(min) = &e.min {
                j.bound(m, min, ">=", summary);
            }
            if let Some(r) = e.max_vs_baseline {
                let bound = format!("<= {r} x baseline");
                match baseline {
                    Against::Baseline(b) => match figure(b, &e.metric) {
                        Some(b) => j.check(
                            m,
                            m <= r * b,
                            format!(
                                "<= {r} x baseline {} = {}",
                                shown(Some(b)),
                                shown(Some(r * b))
                            ),
                        ),
                        None => {
                            j.cannot(bound, &format!("the baseline has no figure {}", e.metric))
                        }
                    },
                    Against::Unusable(why) => {
                        j.cannot(bound, &format!("the baseline cannot be used: {why}"))
                    }
                    Against::Nothing => j.cannot(
                        bound,
                        "no baseline to compare with (run with --baseline DIR)",
                    ),
                }
            }
            if let Some(r) = e.max_vs_floor {
                let quantile = e.metric.rsplit('.').next().unwrap_or("p99");
                match figure(summary, &format!("floor.wake_latency_us.{quantile}")) {
                    Some(f) => j.check(m, m <= r * f, format!("<= {r} x floor {} = {}", shown(Some(f)), shown(Some(r * f)))),
                    None => j.cannot(format!("<= {r} x floor"), "the run measured no floor (a realtime run with [realtime] floor_s > 0 does)"),
                }
            }
        }
        None => j
            .failures
            .push(format!("{} is not in this run's summary", e.metric)),
    }
    Verdict {
        name: e.name.clone(),
        metric: e.metric.clone(),
        measured,
        bound: if j.bounds.is_empty() {
            "-".into()
        } else {
            j.bounds.join(", ")
        },
        pass: j.failures.is_empty(),
        failure: (!j.failures.is_empty()).then(|| j.failures.join("; ")),
        why: e.why.clone(),
    }
}

fn shown(v: Option<f64>) -> String {
    v.map(skyloop_core::numbers::significant)
        .unwrap_or_else(|| "nothing".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn expect(metric: &str) -> Expectation {
        Expectation {
            name: metric.into(),
            metric: metric.into(),
            max: None,
            min: None,
            max_vs_baseline: None,
            max_vs_floor: None,
            why: None,
        }
    }

    #[test]
    fn bounds_hold_or_fail_with_their_reason() {
        let s: Value = serde_json::json!({"timing": {"wake_latency_us": {"p99": 30.0}, "deadline_misses": 0}, "floor": {"wake_latency_us": {"p99": 25.0}}, "degraded": true});
        let v = judge(
            &[Expectation {
                max: Some(Expr::Number(0.0)),
                ..expect("timing.deadline_misses")
            }],
            &s,
            Against::Nothing,
        );
        assert!(v[0].pass);
        let v = judge(
            &[Expectation {
                max_vs_floor: Some(1.3),
                ..expect("timing.wake_latency_us.p99")
            }],
            &s,
            Against::Nothing,
        );
        assert!(v[0].pass, "30 <= 1.3 x 25: {v:?}");
        let v = judge(
            &[Expectation {
                max_vs_floor: Some(1.1),
                ..expect("timing.wake_latency_us.p99")
            }],
            &s,
            Against::Nothing,
        );
        assert!(
            !v[0].pass && v[0].failure.as_deref().unwrap().contains("27.5"),
            "{v:?}"
        );
        let v = judge(
            &[Expectation {
                min: Some(Expr::Number(1.0)),
                ..expect("degraded")
            }],
            &s,
            Against::Nothing,
        );
        assert!(v[0].pass);
        let v = judge(
            &[Expectation {
                max: Some(Expr::Number(1.0)),
                ..expect("ride.body_accel_wk_rms_mps2")
            }],
            &s,
            Against::Nothing,
        );
        assert!(
            !v[0].pass
                && v[0]
                    .failure
                    .as_deref()
                    .unwrap()
                    .contains("not in this run's summary")
        );
        let b: Value = serde_json::json!({"timing": {"wake_latency_us": {"p99": 20.0}}});
        let v = judge(
            &[Expectation {
                max_vs_baseline: Some(1.4),
                ..expect("timing.wake_latency_us.p99")
            }],
            &s,
            Against::Baseline(&b),
        );
        assert!(!v[0].pass, "30 > 1.4 x 20");
        let v = judge(
            &[Expectation {
                max_vs_baseline: Some(1.4),
                ..expect("timing.wake_latency_us.p99")
            }],
            &s,
            Against::Nothing,
        );
        assert!(!v[0].pass && v[0].failure.as_deref().unwrap().contains("no baseline"));
        let v = judge(
            &[Expectation {
                max_vs_baseline: Some(1.4),
                ..expect("timing.wake_latency_us.p99")
            }],
            &s,
            Against::Unusable("b/x.json: not JSON"),
        );
        assert!(
            !v[0].pass
                && v[0]
                    .failure
                    .as_deref()
                    .unwrap()
                    .contains("b/x.json: not JSON"),
            "{v:?}"
        );
    }

    fn bound(text: &str) -> Expr {
        let paths = skyloop_schedule::expect::metric_paths();
        skyloop_schedule::bound_expr::parse(text, &paths).unwrap()
    }

    const REALTIME: &str = r#"{"timing": {"controller_phase_us": 200, "e2e_latency_us": {"p99": 280.0},
        "exec_us": {"controller": {"p99": 28.4}}}, "floor": {"wake_latency_us": {"p99": 31.2}}}"#;

    #[test]
    fn an_expression_bound_shows_each_figure_and_holds_or_fails() {
        let s: Value = serde_json::from_str(REALTIME).unwrap();
        let e2e = |max: &str| Expectation {
            max: Some(bound(max)),
            ..expect("timing.e2e_latency_us.p99")
        };
        let v = judge(
            &[e2e("timing.controller_phase_us + 2 * floor.wake_latency_us.p99 + timing.exec_us.controller.p99")],
            &s,
            Against::Nothing,
        );
        assert!(v[0].pass, "{v:?}");
        assert_eq!(
            v[0].bound,
            "<= timing.controller_phase_us 200.00 + 2 x floor.wake_latency_us.p99 31.200 \
             + timing.exec_us.controller.p99 28.400 = 290.80"
        );
        let v = judge(
            &[e2e(
                "(timing.controller_phase_us + timing.exec_us.controller.p99) * 1.2",
            )],
            &s,
            Against::Nothing,
        );
        assert!(!v[0].pass, "280 > 1.2 x 228.4 = 274.08: {v:?}");
        assert_eq!(
            v[0].failure.as_deref(),
            Some(
                "280.00 is not <= (timing.controller_phase_us 200.00 + \
                 timing.exec_us.controller.p99 28.400) x 1.2 = 274.08"
            )
        );
        let v = judge(
            &[Expectation {
                min: Some(bound("timing.controller_phase_us - 10")),
                ..expect("timing.e2e_latency_us.p99")
            }],
            &s,
            Against::Nothing,
        );
        assert!(
            v[0].pass
                && v[0]
                    .bound
                    .starts_with(">= timing.controller_phase_us 200.00 - 10 = 190.00"),
            "{v:?}"
        );
    }

    #[test]
    fn a_bound_whose_figure_is_missing_fails_naming_it() {
        let s: Value = serde_json::from_str(REALTIME).unwrap();
        let v = judge(
            &[Expectation {
                max: Some(bound("timing.controller_period_us + 1000")),
                ..expect("timing.e2e_latency_us.p99")
            }],
            &s,
            Against::Nothing,
        );
        assert!(!v[0].pass, "{v:?}");
        assert_eq!(v[0].bound, "<= timing.controller_period_us + 1000");
        assert_eq!(
            v[0].failure.as_deref(),
            Some("the bound's figure timing.controller_period_us is not in this run's summary")
        );
    }
}

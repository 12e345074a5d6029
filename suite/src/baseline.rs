//! Baselines: a case's summary kept by `--save-baseline DIR` as
//! `DIR/SUITE/CASE.json`, with the schedule and mode it came from, for
//! `max_vs_baseline` expectations of later runs (`--baseline DIR`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::files::OutRoot;
use super::load::{Case, CaseMode};
use super::outcome::{Outcome, MAX_RESULT_BYTES};

/// The version of the baseline record.
pub const BASELINE_VERSION: u32 = 1;

/// One stored baseline.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baseline {
    /// [`BASELINE_VERSION`].
    pub version: u32,
    /// The case's suite.
    pub suite: String,
    /// The case.
    pub case: String,
    /// The schedule file it ran, as an absolute path where it exists.
    pub schedule: String,
    /// How it ran.
    pub mode: CaseMode,
    /// Its summary.
    pub summary: Value,
}

/// What a case finds to compare with.
#[derive(Debug, Clone)]
pub enum Found {
    /// No `--baseline` was given.
    NotGiven,
    /// The baseline, with a warning when it is of another schedule or mode.
    Summary(Value, Option<String>),
    /// Given, but this case's file is missing or unreadable: why, naming it.
    Unusable(String),
}

fn schedule_id(path: &Path) -> String {
    std::fs::canonicalize(path)
        .unwrap_or_else(|_| path.to_path_buf())
        .display()
        .to_string()
}

fn file(suite: &str, case: &str) -> PathBuf {
    Path::new(suite).join(format!("{case}.json"))
}

/// The baseline of `case` of `suite` in `dir`, if a folder was given.
pub fn find(dir: Option<&Path>, suite: &str, case: &Case) -> Found {
    let Some(dir) = dir else {
        return Found::NotGiven;
    };
    let path = dir.join(file(suite, &case.name));
    let read = skyloop_core::params::read_bounded(&path, MAX_RESULT_BYTES, "a baseline").and_then(
        |text| {
            super::outcome::from_json::<Baseline>(&text)
                .map_err(|e| format!("not a baseline saved by --save-baseline: {e}"))
        },
    );
    let b = match read {
        Ok(b) => b,
        Err(why) => return Found::Unusable(format!("{}: {why}", path.display())),
    };
    if b.version != BASELINE_VERSION {
        return Found::Unusable(format!(
            "{}: baseline version {}, this skyloop reads {BASELINE_VERSION}",
            path.display(),
            b.version
        ));
    }
    let mut differs = Vec::new();
    if b.schedule != schedule_id(&case.schedule) {
        differs.push(format!(
            "the schedule {} (this case runs {})",
            b.schedule,
            schedule_id(&case.schedule)
        ));
    }
    if b.mode != case.mode {
        differs.push(format!(
            "{} mode (this case runs {})",
            b.mode.name(),
            case.mode.name()
        ));
    }
    let note = (!differs.is_empty()).then(|| {
        format!(
            "the baseline {} was saved from {}",
            path.display(),
            differs.join(" and ")
        )
    });
    Found::Summary(b.summary, note)
}

/// Stores every outcome's summary under `dir`; returns how many.
pub fn save(dir: &Path, outcomes: &[Outcome]) -> skyloop_runtime::error::Result<usize> {
    let root = OutRoot::new(dir)?;
    let mut saved = 0;
    for o in outcomes {
        let Some(summary) = &o.summary else { continue };
        let b = Baseline {
            version: BASELINE_VERSION,
            suite: o.suite.clone(),
            case: o.name.clone(),
            schedule: schedule_id(&o.schedule),
            mode: o.mode,
            summary: summary.clone(),
        };
        root.write_json(&file(&o.suite, &o.name), &b)?;
        saved += 1;
    }
    Ok(saved)
}

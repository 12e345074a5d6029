//! Statistics of a sweep over road seeds: the cases of one `[[case]]` that
//! differ only in their seed form a group (one controller on one road, say),
//! and each ride figure gets its mean, spread and 95 % interval over the
//! group; a group with a controller other than passive also gets its change
//! against the passive group of the same values, seed by seed (the same road
//! under both), as a mean relative change with its own interval.

use std::collections::BTreeMap;

use super::outcome::Outcome;
use crate::estimate::{estimate, MeanInterval};
use crate::verdict::figure;
use serde::Serialize;
use skyloop_schedule::expect::RIDE_FIGURES;

/// One figure of a group.
#[derive(Debug, Clone, Serialize)]
pub struct Figure {
    /// Its dotted path in the summary.
    pub metric: String,
    /// Over the group's seeds.
    pub value: MeanInterval,
    /// Relative change against passive on the same seeds (-0.17 is 17 % lower).
    pub change_vs_passive: Option<MeanInterval>,
    /// The value of each seed, in seed order, for the histograms.
    pub values: Vec<f64>,
}

/// Cases that differ only in their seed.
#[derive(Debug, Clone, Serialize)]
pub struct Group {
    /// Suite.
    pub suite: String,
    /// The `[[case]]` swept.
    pub base: String,
    /// The other swept keys' values, `law=skyhook` (empty when only seeds vary).
    pub label: String,
    /// Its seeds.
    pub seeds: usize,
    /// Each ride figure.
    pub figures: Vec<Figure>,
}

fn is_seed(key: &str) -> bool {
    key.rsplit('.').next() == Some("seed")
}

/// The sweep's other values of a case, and its seed.
fn split(o: &Outcome) -> Option<(Vec<(String, String)>, String)> {
    let seed = o
        .sweep
        .iter()
        .filter(|(k, _)| is_seed(k))
        .map(|(_, v)| v.clone())
        .collect::<Vec<_>>()
        .join(",");
    (!seed.is_empty()).then(|| {
        (
            o.sweep
                .iter()
                .filter(|(k, _)| !is_seed(k))
                .cloned()
                .collect(),
            seed,
        )
    })
}

/// A group's key: suite, `[[case]]`, and the swept values other than the seed.
type GroupKey = (String, String, Vec<(String, String)>);

/// The groups of `outcomes`, in the order their first case appears.
pub fn groups(outcomes: &[Outcome]) -> Vec<Group> {
    // (suite, base, other values) -> seed -> summary
    let mut order: Vec<GroupKey> = Vec::new();
    let mut by: BTreeMap<GroupKey, BTreeMap<String, &serde_json::Value>> = BTreeMap::new();
    for o in outcomes {
        let (Some((others, seed)), Some(s)) = (split(o), o.summary.as_ref()) else {
            continue;
        };
        let key = (o.suite.clone(), o.base.clone(), others);
        if !by.contains_key(&key) {
            order.push(key.clone());
        }
        by.entry(key).or_default().insert(seed, s);
    }
    let metrics: Vec<String> = RIDE_FIGURES.iter().map(|n| format!("ride.{n}")).collect();
    let mut out = Vec::new();
    for key in order {
        let runs = &by[&key];
        if runs.len() < 2 {
            continue;
        }
        let passive = {
            let mut p = key.clone();
            let law = p.2.iter_mut().find(|(k, _)| k == "controller.law");
            match law {
                Some((_, v)) if v != "passive" => {
                    *v = "passive".into();
                    by.get(&p)
                }
                _ => None,
            }
        };
        let figures = metrics
            .iter()
            .filter_map(|m| {
                let values: Vec<f64> = runs.values().filter_map(|s| figure(s, m)).collect();
                let value = estimate(&values)?;
                let change_vs_passive = passive.and_then(|p| {
                    let changes: Vec<f64> = runs
                        .iter()
                        .filter_map(|(seed, s)| Some((figure(s, m)?, figure(p.get(seed)?, m)?)))
                        .filter(|(_, base)| *base != 0.0)
                        .map(|(x, base)| x / base - 1.0)
                        .collect();
                    estimate(&changes)
                });
                Some(Figure {
                    metric: m.clone(),
                    value,
                    change_vs_passive,
                    values,
                })
            })
            .collect();
        let label = key
            .2
            .iter()
            .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
            .collect::<Vec<_>>()
            .join(" ");
        out.push(Group {
            suite: key.0.clone(),
            base: key.1.clone(),
            label,
            seeds: runs.len(),
            figures,
        });
    }
    out
}

//! The envelope table: a sweep's cells (every swept value but the law and the
//! road seed) with each law's figures side by side, the best of the control
//! laws, whether it is significantly better than the next one on the same
//! roads, and, where no law beats passive, what the dampers' own range gives:
//! the MR dampers held at 0 A (the floor of their force) and at 2 A (the
//! ceiling), the physical envelope any law of these dampers lives inside.
//!
//! Every figure here is better lower (less acceleration, roll, yaw rate, tyre
//! load variation and travel). "Significant" is a paired test over the road
//! seeds both laws ran on: the 95 % t-interval of the seed-by-seed difference
//! excludes zero. Pairing removes the spread between roads, which is most of
//! the spread of one law's figures.

use std::collections::BTreeMap;

use serde::Serialize;

use super::outcome::Outcome;
use crate::estimate::{estimate, MeanInterval};
use crate::verdict::figure;

/// The figures of the envelope table, with their headings.
pub const ENVELOPE_FIGURES: [(&str, &str); 5] = [
    ("ride.body_accel_wk_rms_mps2", "Wk RMS (m/s^2)"),
    ("ride.roll_angle_peak_rad", "roll peak (rad)"),
    ("ride.yaw_rate_peak_radps", "yaw rate peak (rad/s)"),
    ("ride.tire_load_rms_n", "tyre load RMS (N)"),
    ("ride.suspension_travel_max_m", "suspension travel (m)"),
];

/// The laws compared for "best"; the constant laws are the bounds.
pub const CONTROL_LAWS: [&str; 3] = ["passive", "skyhook", "nnpid"];

/// The name of the constant law at `current` (as the sweep writes it, "2.0"): `all 2.0 A`.
pub fn constant_name(current: &str) -> String {
    format!("all {current} A")
}

/// One law in one cell.
#[derive(Debug, Clone, Serialize)]
pub struct LawFigure {
    /// The law: passive, skyhook, nnpid, or `all X A`.
    pub law: String,
    /// Over the cell's seeds.
    pub value: MeanInterval,
}

/// What the dampers' own range gives where no control law beats passive.
#[derive(Debug, Clone, Serialize)]
pub struct Bound {
    /// Mean of the dampers held at 0 A.
    pub floor_mean: f64,
    /// Mean of the dampers held at 2 A (the largest constant current of the cell).
    pub ceiling_mean: f64,
    /// Whether either constant current does significantly better than passive:
    /// then the loss is the laws', not the dampers' physics.
    pub constant_beats_passive: bool,
    /// A reference law of the cell (neither a control law nor a constant one,
    /// such as Eq. 8's on-off sky-hook) that does significantly better than
    /// passive: a law of these dampers can, at the cost its other figures show.
    pub reference_beats_passive: Option<String>,
}

/// One figure of one cell.
#[derive(Debug, Clone, Serialize)]
pub struct CellFigure {
    /// Its dotted path in the summary.
    pub metric: String,
    /// Every law of the cell, control laws first.
    pub laws: Vec<LawFigure>,
    /// The control law of the lowest mean.
    pub best: Option<String>,
    /// The control law of the next lowest mean.
    pub next: Option<String>,
    /// The paired difference best - next over their common seeds.
    pub best_minus_next: Option<MeanInterval>,
    /// Its interval lies below zero.
    pub significant: bool,
    /// The paired relative change of the best against passive (`None` when
    /// passive is the best, or is missing).
    pub best_vs_passive: Option<MeanInterval>,
    /// Where the best control law is not significantly better than passive:
    /// the constant laws' figures, the measured reason.
    pub bound: Option<Bound>,
}

/// One cell of the envelope.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    /// Suite.
    pub suite: String,
    /// The `[[case]]`.
    pub base: String,
    /// The swept values other than law and seed, `class=B load=laden speed_kmh=80.0`.
    pub label: String,
    /// Held out of training.
    pub held_out: bool,
    /// Seeds (of the law with most).
    pub seeds: usize,
    /// Each envelope figure.
    pub figures: Vec<CellFigure>,
}

/// The law a case ran, from its swept values: `controller.law`, with a
/// constant law named by its currents, and a law whose other `controller.*`
/// keys are swept named with them (`skyhook (skyhook.law=on_off)`): a
/// reference beside the control laws, never one of them. None when the law is
/// not swept.
fn law_of(sweep: &[(String, String)]) -> Option<String> {
    let law = sweep.iter().find(|(k, _)| k == "controller.law")?.1.clone();
    if law == "constant" {
        let currents = sweep
            .iter()
            .find(|(k, _)| k == "controller.currents_a")
            .map(|(_, v)| v.as_str())
            .unwrap_or("?");
        return Some(constant_name(currents));
    }
    let variant: Vec<String> = sweep
        .iter()
        .filter_map(|(k, v)| {
            let key = k.strip_prefix("controller.")?;
            (key != "law").then(|| format!("{key}={v}"))
        })
        .collect();
    if variant.is_empty() {
        Some(law)
    } else {
        Some(format!("{law} ({})", variant.join(", ")))
    }
}

fn is_seed(key: &str) -> bool {
    key.rsplit('.').next() == Some("seed")
}

/// The paired differences `a - b` (or relative changes `a / b - 1`) over the seeds both have.
fn paired(
    a: &BTreeMap<String, f64>,
    b: &BTreeMap<String, f64>,
    relative: bool,
) -> Option<MeanInterval> {
    let d: Vec<f64> = a
        .iter()
        .filter_map(|(seed, x)| {
            let y = b.get(seed)?;
            if relative {
                (*y != 0.0).then(|| x / y - 1.0)
            } else {
                Some(x - y)
            }
        })
        .collect();
    estimate(&d)
}

/// (suite, base, other values) -> law -> seed -> summary.
type ByCell<'a> = BTreeMap<String, BTreeMap<String, &'a serde_json::Value>>;

/// The cells of `outcomes` whose `[[case]]` sweeps the law, in the order their
/// first case appears; a cell needs two laws or more.
pub fn cells(outcomes: &[Outcome]) -> Vec<Cell> {
    type Key = (String, String, Vec<(String, String)>);
    let mut order: Vec<Key> = Vec::new();
    let mut held: BTreeMap<Key, bool> = BTreeMap::new();
    let mut by: BTreeMap<Key, ByCell> = BTreeMap::new();
    for o in outcomes {
        let (Some(law), Some(s)) = (law_of(&o.sweep), o.summary.as_ref()) else {
            continue;
        };
        let seed: String = o
            .sweep
            .iter()
            .filter(|(k, _)| is_seed(k))
            .map(|(_, v)| v.as_str())
            .collect::<Vec<_>>()
            .join(",");
        if seed.is_empty() {
            continue;
        }
        let others: Vec<(String, String)> = o
            .sweep
            .iter()
            .filter(|(k, _)| !is_seed(k) && !k.starts_with("controller."))
            .cloned()
            .collect();
        let key = (o.suite.clone(), o.base.clone(), others);
        if !by.contains_key(&key) {
            order.push(key.clone());
        }
        *held.entry(key.clone()).or_default() |= o.held_out;
        by.entry(key)
            .or_default()
            .entry(law)
            .or_default()
            .insert(seed, s);
    }
    let mut out = Vec::new();
    for key in order {
        let laws = &by[&key];
        if laws.len() < 2 {
            continue;
        }
        // Control laws first in their fixed order, then the constant ones by current.
        let mut names: Vec<&String> = laws.keys().collect();
        names.sort_by_key(|n| {
            let rank = CONTROL_LAWS
                .iter()
                .position(|c| c == n)
                .unwrap_or(CONTROL_LAWS.len());
            let current: f64 = n
                .strip_prefix("all ")
                .and_then(|r| r.strip_suffix(" A"))
                .and_then(|c| c.parse().ok())
                .unwrap_or(f64::INFINITY);
            (rank, (current * 1e6) as i64, (*n).clone())
        });
        let figures = ENVELOPE_FIGURES
            .iter()
            .map(|(m, _)| {
                let values: BTreeMap<&String, BTreeMap<String, f64>> = names
                    .iter()
                    .map(|n| {
                        let seeds = laws[*n]
                            .iter()
                            .filter_map(|(seed, s)| Some((seed.clone(), figure(s, m)?)))
                            .collect();
                        (*n, seeds)
                    })
                    .collect();
                cell_figure(m, &names, &values)
            })
            .collect();
        let label = key
            .2
            .iter()
            .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
            .collect::<Vec<_>>()
            .join(" ");
        out.push(Cell {
            suite: key.0.clone(),
            base: key.1.clone(),
            label,
            held_out: held[&key],
            seeds: laws.values().map(|s| s.len()).max().unwrap_or(0),
            figures,
        });
    }
    out
}

/// One figure of a cell from each law's seed-by-seed values.
pub fn cell_figure(
    metric: &str,
    names: &[&String],
    values: &BTreeMap<&String, BTreeMap<String, f64>>,
) -> CellFigure {
    let laws: Vec<LawFigure> = names
        .iter()
        .filter_map(|n| {
            let v: Vec<f64> = values[*n].values().copied().collect();
            Some(LawFigure {
                law: (*n).clone(),
                value: estimate(&v)?,
            })
        })
        .collect();
    let mut control: Vec<&LawFigure> = laws
        .iter()
        .filter(|l| CONTROL_LAWS.contains(&l.law.as_str()))
        .collect();
    control.sort_by(|a, b| a.value.mean.total_cmp(&b.value.mean));
    // A figure no law changes (the yaw rate of a straight run, zero) has no best.
    let same = control.len() > 1 && control.windows(2).all(|w| w[0].value == w[1].value);
    let best = control.first().filter(|_| !same).map(|l| l.law.clone());
    let next = control.get(1).filter(|_| !same).map(|l| l.law.clone());
    let series = |name: &str| {
        values
            .iter()
            .find(|(n, _)| n.as_str() == name)
            .map(|(_, v)| v)
    };
    let best_minus_next = match (&best, &next) {
        (Some(b), Some(n)) => paired(series(b).unwrap(), series(n).unwrap(), false),
        _ => None,
    };
    let significant = best_minus_next.is_some_and(|d| d.high < 0.0);
    let passive = series("passive");
    let best_vs_passive = match (&best, passive) {
        (Some(b), Some(p)) if b != "passive" => paired(series(b).unwrap(), p, true),
        _ => None,
    };
    let beats_passive = best_vs_passive.is_some_and(|c| c.high < 0.0);
    let constants: Vec<&LawFigure> = laws.iter().filter(|l| l.law.starts_with("all ")).collect();
    let beats = |law: &str, passive: &BTreeMap<String, f64>| {
        paired(series(law).unwrap(), passive, false).is_some_and(|d| d.high < 0.0)
    };
    let bound = match (passive, constants.first(), constants.last()) {
        (Some(p), Some(floor), Some(ceiling)) if !beats_passive => Some(Bound {
            floor_mean: floor.value.mean,
            ceiling_mean: ceiling.value.mean,
            constant_beats_passive: constants.iter().any(|c| beats(&c.law, p)),
            reference_beats_passive: laws
                .iter()
                .filter(|l| !CONTROL_LAWS.contains(&l.law.as_str()) && !l.law.starts_with("all "))
                .find(|l| beats(&l.law, p))
                .map(|l| l.law.clone()),
        }),
        _ => None,
    };
    CellFigure {
        metric: metric.to_string(),
        laws,
        best,
        next,
        best_minus_next,
        significant,
        best_vs_passive,
        bound,
    }
}

/// How many cells a law is best in: (law, significantly, not significantly).
pub type BestCount = (String, usize, usize);

/// Per figure, the cells where each control law is best.
pub fn best_counts(cells: &[Cell]) -> Vec<(String, Vec<BestCount>)> {
    ENVELOPE_FIGURES
        .iter()
        .map(|(m, _)| {
            let counts = CONTROL_LAWS
                .iter()
                .map(|law| {
                    let of = |sig: bool| {
                        cells
                            .iter()
                            .filter_map(|c| c.figures.iter().find(|f| f.metric == *m))
                            .filter(|f| f.best.as_deref() == Some(*law) && f.significant == sig)
                            .count()
                    };
                    (law.to_string(), of(true), of(false))
                })
                .collect();
            (m.to_string(), counts)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::load::CaseMode;

    fn outcome(law: &[(&str, &str)], seed: u32, wk: f64, held_out: bool) -> Outcome {
        let mut sweep: Vec<(String, String)> = vec![("road.class".into(), "B".into())];
        sweep.extend(law.iter().map(|(k, v)| (k.to_string(), v.to_string())));
        sweep.push(("road.seed".into(), seed.to_string()));
        Outcome {
            index: 0,
            suite: "s".into(),
            name: format!("c{seed}"),
            mode: CaseMode::Simulate,
            schedule: "x.toml".into(),
            base: "ride".into(),
            sweep,
            held_out,
            wall_s: 0.0,
            error: None,
            verdicts: vec![],
            baseline: None,
            baseline_note: None,
            folder: Default::default(),
            summary: Some(serde_json::json!({ "ride": { "body_accel_wk_rms_mps2": wk } })),
            trace: None,
        }
    }

    const PASSIVE: &[(&str, &str)] = &[("controller.law", "passive")];
    const SKYHOOK: &[(&str, &str)] = &[("controller.law", "skyhook")];
    const NNPID: &[(&str, &str)] = &[("controller.law", "nnpid")];
    const ZERO: &[(&str, &str)] = &[
        ("controller.law", "constant"),
        ("controller.currents_a", "0.0"),
    ];
    const TWO: &[(&str, &str)] = &[
        ("controller.law", "constant"),
        ("controller.currents_a", "2.0"),
    ];

    fn wk(c: &Cell) -> &CellFigure {
        &c.figures[0]
    }

    #[test]
    fn a_paired_difference_is_significant_where_the_intervals_overlap() {
        // Roads 1..=5 spread the figure from 1 to 5; sky-hook is 0.1 lower on every
        // road, NN-PID 0.05 lower. Each law's interval of the mean is about +-2,
        // so they overlap, but sky-hook - NN-PID is -0.05 on every road: its
        // interval is [-0.05, -0.05], significant. (Exactly -0.05 up to rounding.)
        let mut o = Vec::new();
        for s in 1..=5u32 {
            let road = s as f64;
            o.push(outcome(PASSIVE, s, road, true));
            o.push(outcome(SKYHOOK, s, road - 0.1, true));
            o.push(outcome(NNPID, s, road - 0.05, true));
        }
        let cells = cells(&o);
        assert_eq!(cells.len(), 1);
        let c = &cells[0];
        assert!(c.held_out);
        assert_eq!((c.label.as_str(), c.seeds), ("class=B", 5));
        let f = wk(c);
        assert_eq!(f.best.as_deref(), Some("skyhook"));
        assert_eq!(f.next.as_deref(), Some("nnpid"));
        let d = f.best_minus_next.unwrap();
        assert!((d.mean + 0.05).abs() < 1e-12 && d.sd < 1e-12, "{d:?}");
        assert!(f.significant);
        // Sky-hook against passive: (road - 0.1) / road - 1 = -0.1 / road, by hand.
        let hand: Vec<f64> = (1..=5).map(|s| -0.1 / s as f64).collect();
        let mean = hand.iter().sum::<f64>() / 5.0;
        assert!((f.best_vs_passive.unwrap().mean - mean).abs() < 1e-12);
        assert!(f.bound.is_none());
        // The means' intervals overlap: an unpaired test would not see it.
        let sky = f.laws.iter().find(|l| l.law == "skyhook").unwrap().value;
        let nn = f.laws.iter().find(|l| l.law == "nnpid").unwrap().value;
        assert!(sky.high > nn.low);
    }

    #[test]
    fn the_interval_of_a_small_sample_is_the_t_interval_by_hand() {
        // Passive 2, 4, 6 on three roads, NN-PID 1, 4, 4: paired differences
        // -1, 0, -2: mean -1, sd 1, half-width t(0.975, 2) 4.303 / sqrt(3) = 2.484.
        let mut o = Vec::new();
        for (s, (p, n)) in [(2.0, 1.0), (4.0, 4.0), (6.0, 4.0)].into_iter().enumerate() {
            o.push(outcome(PASSIVE, s as u32, p, false));
            o.push(outcome(NNPID, s as u32, n, false));
        }
        let cells = cells(&o);
        let f = wk(&cells[0]);
        assert_eq!(f.best.as_deref(), Some("nnpid"));
        let d = f.best_minus_next.unwrap();
        assert!((d.mean + 1.0).abs() < 1e-12 && (d.sd - 1.0).abs() < 1e-12);
        let half = 4.302_653 / 3f64.sqrt();
        assert!((d.high - (-1.0 + half)).abs() < 1e-5, "{d:?}");
        assert!(!f.significant);
        // Passive's own interval: mean 4, sd 2, half-width 4.303 * 2 / sqrt(3).
        let p = f.laws.iter().find(|l| l.law == "passive").unwrap().value;
        assert!((p.mean - 4.0).abs() < 1e-12 && (p.high - 4.0 - 2.0 * half).abs() < 1e-5);
    }

    #[test]
    fn where_no_law_beats_passive_the_constant_laws_give_the_reason() {
        // Every law gives the same figure on each road but 0 A, which is
        // higher, and 2 A, higher still: the dampers cannot do better here.
        let mut o = Vec::new();
        for s in 1..=4u32 {
            let road = 1.0 + 0.1 * s as f64;
            o.push(outcome(PASSIVE, s, road, false));
            o.push(outcome(SKYHOOK, s, road + 0.01 * (s % 2) as f64, false));
            o.push(outcome(NNPID, s, road + 0.02, false));
            o.push(outcome(ZERO, s, road + 0.3, false));
            o.push(outcome(TWO, s, road + 0.5, false));
        }
        let cells = cells(&o);
        let f = wk(&cells[0]);
        let names: Vec<&str> = f.laws.iter().map(|l| l.law.as_str()).collect();
        assert_eq!(
            names,
            ["passive", "skyhook", "nnpid", "all 0.0 A", "all 2.0 A"]
        );
        assert_eq!(f.best.as_deref(), Some("passive"));
        let b = f.bound.as_ref().unwrap();
        assert!((b.floor_mean - (1.25 + 0.3)).abs() < 1e-12);
        assert!((b.ceiling_mean - (1.25 + 0.5)).abs() < 1e-12);
        assert!(!b.constant_beats_passive);
        // And when 0 A does better than passive on every road, the loss is the laws'.
        let mut o2 = Vec::new();
        for s in 1..=4u32 {
            let road = 1.0 + 0.1 * s as f64;
            o2.push(outcome(PASSIVE, s, road, false));
            o2.push(outcome(NNPID, s, road + 0.02, false));
            o2.push(outcome(ZERO, s, road - 0.2, false));
            o2.push(outcome(TWO, s, road + 0.5, false));
        }
        let c2 = cells_of(&o2);
        let f = wk(&c2);
        assert!(f.bound.as_ref().unwrap().constant_beats_passive);
        let counts = best_counts(&cells);
        assert_eq!(counts[0].1[0], ("passive".to_string(), 0, 1));
    }

    #[test]
    fn a_law_with_other_controller_keys_is_a_reference_named_by_them() {
        // On-off sky-hook beside the control laws: listed after them, never
        // "best", and named where it beats passive, which no law here does.
        const ON_OFF: &[(&str, &str)] = &[
            ("controller.law", "skyhook"),
            ("controller.skyhook.law", "on_off"),
        ];
        let mut o = Vec::new();
        for s in 1..=4u32 {
            let road = 1.0 + 0.1 * s as f64;
            o.push(outcome(PASSIVE, s, road, false));
            o.push(outcome(SKYHOOK, s, road + 0.02, false));
            o.push(outcome(NNPID, s, road + 0.03, false));
            o.push(outcome(ON_OFF, s, road - 0.1, false));
            o.push(outcome(ZERO, s, road + 0.3, false));
            o.push(outcome(TWO, s, road + 0.5, false));
        }
        let c = cells_of(&o);
        let f = wk(&c);
        let names: Vec<&str> = f.laws.iter().map(|l| l.law.as_str()).collect();
        assert_eq!(
            names,
            [
                "passive",
                "skyhook",
                "nnpid",
                "all 0.0 A",
                "all 2.0 A",
                "skyhook (skyhook.law=on_off)"
            ]
        );
        assert_eq!(f.best.as_deref(), Some("passive"));
        let b = f.bound.as_ref().unwrap();
        assert!(!b.constant_beats_passive);
        assert_eq!(
            b.reference_beats_passive.as_deref(),
            Some("skyhook (skyhook.law=on_off)")
        );
        let counts = best_counts(&[c]);
        assert!(counts[0]
            .1
            .iter()
            .all(|(law, _, _)| !law.contains("on_off")));
    }

    fn cells_of(o: &[Outcome]) -> Cell {
        cells(o).remove(0)
    }
}

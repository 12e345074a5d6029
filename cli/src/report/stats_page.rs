//! `stats.html` and `stats.json`: the statistics of a sweep's seed groups, with
//! one picture of histograms per swept case.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use skyloop_core::numbers::significant;
use skyloop_suite::{Group, OutRoot};

use super::{esc, head};
use crate::plot::{self, Panel, Series};

/// The figures the statistics page draws as histograms, with their units.
const HISTOGRAMS: [(&str, &str); 3] = [
    ("ride.body_accel_wk_rms_mps2", "Wk RMS (m/s^2)"),
    ("ride.roll_angle_peak_rad", "roll peak (rad)"),
    ("ride.tire_load_rms_n", "tyre load RMS (N)"),
];

/// `stats.html`, `stats.json` and one histogram picture per swept case.
pub(super) fn write(root: &OutRoot, groups: &[Group]) -> Result<()> {
    root.write_json(Path::new("stats.json"), &groups)?;
    let mut h = head("skyloop test: statistics");
    h += "<h1>Statistics over the seeds</h1><p>Mean, sample standard deviation and the 95 % confidence interval of the mean (Student's t); \
          the change against passive is the mean of each seed's relative change, with its interval.</p>";
    let mut bases: Vec<(&str, &str)> = groups
        .iter()
        .map(|g| (g.suite.as_str(), g.base.as_str()))
        .collect();
    bases.dedup();
    for (suite, base) in bases {
        let members: Vec<&Group> = groups
            .iter()
            .filter(|g| g.suite == suite && g.base == base)
            .collect();
        let _ = write!(h, "<h2>{} / {}</h2><table><tr><th>group</th><th>seeds</th><th>figure</th><th>mean</th><th>sd</th><th>95 % interval</th><th>change against passive</th></tr>", esc(suite), esc(base));
        for g in &members {
            for f in &g.figures {
                let v = &f.value;
                let change = f
                    .change_vs_passive
                    .map(|c| {
                        format!(
                            "{:+.1} % [{:+.1}, {:+.1}]",
                            c.mean * 100.0,
                            c.low * 100.0,
                            c.high * 100.0
                        )
                    })
                    .unwrap_or_else(|| "-".into());
                let _ = write!(h, "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>[{}, {}]</td><td>{change}</td></tr>", esc(&g.label), g.seeds, esc(&f.metric), significant(v.mean), significant(v.sd), significant(v.low), significant(v.high));
            }
        }
        h += "</table>";
        let file = format!("img/stats_{suite}__{base}.png");
        let series: Vec<Vec<Series>> = HISTOGRAMS
            .iter()
            .map(|(m, _)| {
                let found: Vec<(&str, &[f64])> = members
                    .iter()
                    .filter_map(|g| {
                        g.figures
                            .iter()
                            .find(|f| f.metric == *m)
                            .map(|f| (g.label.as_str(), f.values.as_slice()))
                    })
                    .collect();
                // One set of bins for every group, so their spreads compare.
                let range = found
                    .iter()
                    .flat_map(|(_, v)| v.iter())
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                        (a.min(*x), b.max(*x))
                    });
                found
                    .iter()
                    .map(|(label, v)| binned(label, v, range))
                    .collect()
            })
            .collect();
        let panels: Vec<Panel> = HISTOGRAMS
            .iter()
            .zip(&series)
            .map(|((_, unit), s)| Panel {
                title: "seeds per bin, one line per group",
                x_label: unit,
                y_label: "seeds",
                series: s,
                ..Default::default()
            })
            .collect();
        plot::grid(
            &root.file(Path::new(&file))?,
            &format!("{suite} / {base}: spread over the seeds"),
            &panels,
            3,
        )?;
        let _ = write!(h, "<img src=\"{file}\" alt=\"histograms\">");
    }
    h += "</body></html>\n";
    root.write(Path::new("stats.html"), h.as_bytes())?;
    Ok(())
}

/// A histogram of `v` in 24 equal bins over `(lo, hi)`, as the outline of its bars.
fn binned(label: &str, v: &[f64], (lo, hi): (f64, f64)) -> Series {
    const BINS: usize = 24;
    let width = ((hi - lo) / BINS as f64).max(f64::MIN_POSITIVE);
    let mut counts = [0u32; BINS];
    for x in v {
        counts[(((x - lo) / width) as usize).min(BINS - 1)] += 1;
    }
    let mut points = vec![(lo, 0.0)];
    for (i, c) in counts.iter().enumerate() {
        let (a, b) = (lo + i as f64 * width, lo + (i + 1) as f64 * width);
        points.extend([(a, *c as f64), (b, *c as f64)]);
    }
    points.push((hi, 0.0));
    Series {
        label: label.into(),
        points,
    }
}

//! `envelope.html` and `envelope.json`: the envelope table of a sweep's cells
//! (skyloop_suite::envelope). One row per cell, one column group per figure:
//! each law's mean with its 95 % interval; the best control law's cell is
//! coloured by law, full where it is significantly better than the next one
//! on the same roads, pale where not; where no control law beats passive, the
//! constant laws' figures say what the dampers' range allows. Held-out cells
//! are marked.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use skyloop_core::numbers::significant;
use skyloop_suite::envelope::{best_counts, Cell, CellFigure, ENVELOPE_FIGURES};
use skyloop_suite::OutRoot;

use super::{esc, head};

/// A law's colour: (significant, not significant).
fn colour(law: &str) -> (&'static str, &'static str) {
    match law {
        "passive" => ("#b0b0b0", "#e6e6e6"),
        "skyhook" => ("#6fa8dc", "#d4e6f5"),
        "nnpid" => ("#6aa84f", "#d5ebcc"),
        _ => ("#f6b26b", "#fbe3c9"),
    }
}

/// The verdict of one figure of one cell, in words.
fn verdict(f: &CellFigure) -> String {
    let Some(best) = &f.best else {
        return "the same under every law".into();
    };
    let mut s = match (&f.next, f.best_minus_next) {
        (Some(next), Some(d)) => format!(
            "{best} by {} vs {next}{}",
            significant(-d.mean),
            if f.significant {
                " (significant)"
            } else {
                " (not significant)"
            }
        ),
        _ => best.clone(),
    };
    if let Some(c) = f.best_vs_passive {
        let _ = write!(
            s,
            "; {:+.1} % vs passive [{:+.1}, {:+.1}]",
            c.mean * 100.0,
            c.low * 100.0,
            c.high * 100.0
        );
    }
    if let Some(b) = &f.bound {
        let _ = write!(
            s,
            "; bounded: all 0 A gives {}, the highest constant current {}{}",
            significant(b.floor_mean),
            significant(b.ceiling_mean),
            if b.constant_beats_passive {
                ", and a constant current beats passive: the laws lose here, not the dampers"
            } else {
                ", neither beats passive"
            }
        );
        if let Some(r) = &b.reference_beats_passive {
            let _ = write!(
                s,
                "; {r} beats passive: a law of these dampers can, at the cost its other figures show"
            );
        }
    }
    s
}

/// Writes the page and its data.
pub(super) fn write(root: &OutRoot, cells: &[Cell]) -> Result<()> {
    root.write_json(Path::new("envelope.json"), &cells)?;
    let mut h = head("skyloop test: envelope");
    h += "<style>td.best{font-weight:bold} tr.held td.cell{font-style:italic;background:#fff3c4} \
          td.num{white-space:nowrap;font-size:90%} td.why{font-size:80%;max-width:18em}</style>";
    h += "<h1>The envelope</h1><p>Each cell over its road seeds: every law's mean and its 95 % interval \
          (Student's t). Every figure is better lower. The best of passive, sky-hook and NN-PID is coloured by law \
          (passive grey, sky-hook blue, NN-PID green): full where its paired difference from the next law over the \
          same roads has a 95 % interval below zero (significant), pale where not. The dampers held at 0 A and at 2 A \
          are the physical envelope: where no control law is significantly better than passive, the note gives what \
          they measure. Any other law (one named with more of its keys, such as Eq. 8's on-off sky-hook) is a \
          reference, never the best; where it beats passive, the note says so: a law of these dampers can, at the \
          cost its other figures show. <i>Held-out</i> cells (yellow) are never trained on.</p>";
    // Counts first: how often each law is best, per figure.
    h += "<h2>Cells where each law is best</h2><table><tr><th>figure</th>";
    for law in skyloop_suite::envelope::CONTROL_LAWS {
        let _ = write!(h, "<th>{law} (significant / not)</th>");
    }
    h += "</tr>";
    for ((_, counts), (_, title)) in best_counts(cells).iter().zip(ENVELOPE_FIGURES) {
        let _ = write!(h, "<tr><td>{}</td>", esc(title));
        for (_, sig, not) in counts {
            let _ = write!(h, "<td>{sig} / {not}</td>");
        }
        h += "</tr>";
    }
    h += "</table>";
    let mut suites: Vec<&str> = cells.iter().map(|c| c.suite.as_str()).collect();
    suites.dedup();
    for suite in suites {
        let members: Vec<&Cell> = cells.iter().filter(|c| c.suite == suite).collect();
        let laws: Vec<String> = members
            .iter()
            .flat_map(|c| {
                c.figures
                    .iter()
                    .flat_map(|f| f.laws.iter().map(|l| l.law.clone()))
            })
            .fold(Vec::new(), |mut v, l| {
                if !v.contains(&l) {
                    v.push(l);
                }
                v
            });
        let _ = write!(
            h,
            "<h2>{}</h2><table><tr><th rowspan=\"2\">cell</th><th rowspan=\"2\">seeds</th>",
            esc(suite)
        );
        for (_, title) in ENVELOPE_FIGURES {
            let _ = write!(h, "<th colspan=\"{}\">{}</th>", laws.len() + 1, esc(title));
        }
        h += "</tr><tr>";
        for _ in ENVELOPE_FIGURES {
            for l in &laws {
                let _ = write!(h, "<th>{}</th>", esc(l));
            }
            h += "<th>note</th>";
        }
        h += "</tr>";
        for c in members {
            let _ = write!(
                h,
                "<tr class=\"{}\"><td class=\"cell\">{} {}{}</td><td>{}</td>",
                if c.held_out { "held" } else { "" },
                esc(&c.base),
                esc(&c.label),
                if c.held_out { " (held out)" } else { "" },
                c.seeds
            );
            for f in &c.figures {
                for l in &laws {
                    match f.laws.iter().find(|x| &x.law == l) {
                        Some(x) => {
                            let v = x.value;
                            let is_best = f.best.as_deref() == Some(l.as_str());
                            let style = if is_best {
                                let (full, pale) = colour(l);
                                format!(
                                    " style=\"background:{}\"",
                                    if f.significant { full } else { pale }
                                )
                            } else {
                                String::new()
                            };
                            let _ = write!(
                                h,
                                "<td class=\"num{}\"{style} title=\"95 % interval [{}, {}]\">{}<br>[{}, {}]</td>",
                                if is_best { " best" } else { "" },
                                significant(v.low),
                                significant(v.high),
                                significant(v.mean),
                                significant(v.low),
                                significant(v.high)
                            );
                        }
                        None => h += "<td>-</td>",
                    }
                }
                let _ = write!(h, "<td class=\"why\">{}</td>", esc(&verdict(f)));
            }
            h += "</tr>";
        }
        h += "</table>";
    }
    h += "</body></html>\n";
    root.write(Path::new("envelope.html"), h.as_bytes())?;
    Ok(())
}

//! `skyloop replay DIR`: re-runs a run's closed loop offline from its resolved
//! schedule and the decisions its nodes wrote, and says whether the result
//! equals the run's bit for bit (`skyloop_runtime::replay`).

use std::path::{Path, PathBuf};

use skyloop_suite::OutRoot;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use skyloop_runtime::replay;

use crate::plot::{self, Panel, Series};

/// Arguments of `skyloop replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The run folder (from `skyloop run` or a `skyloop test` case).
    pub run: PathBuf,
    /// Where to write the replay's summary.json and timeline.png (default DIR/replay).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Exit status: 0 when the replay equals the run, 1 when it does not (the
/// first difference is printed), 2 when the folder cannot be replayed.
pub fn run(args: &ReplayArgs) -> Result<ExitCode> {
    let r = replay::replay(&args.run)?;
    let summary = &r.summary;
    let (figures_path, figures) = replay::run_figures(&args.run)?;
    // The replay's files go under their own folder, never into the run's own
    // (its summary.json would be replaced, and a second replay compare with
    // the first), and never through a link planted there.
    let out = match &args.out {
        Some(o) => o.clone(),
        None => OutRoot::new(&args.run)?.dir(Path::new("replay"))?,
    };
    if same_folder(&out, &args.run) {
        anyhow::bail!(
            "{}: --out is the run folder itself, whose summary.json the replay would replace; give another folder (the default is {})",
            out.display(),
            args.run.join("replay").display()
        );
    }
    let root = OutRoot::new(&out)?;
    root.write_json(Path::new("summary.json"), summary)?;
    draw_timeline(&r, &root.file(Path::new("timeline.png"))?)?;
    if let Some(m) = &r.misses {
        root.write_json(Path::new(skyloop_runtime::misses::MISSES_FILE), &m.file())?;
    }
    let differences = replay::compare(summary, &figures);
    let mut what = format!(
        "{} cycles, {} controller activations",
        summary.cycles, summary.activations
    );
    if summary.recorded_inputs > 0 {
        // Their commands were still computed again and checked.
        let n = summary.recorded_inputs;
        what += &format!(
            " ({n} {} the recorded input: the link lost messages)",
            if n == 1 {
                "activation took"
            } else {
                "activations took"
            }
        );
    }
    if differences.is_empty() {
        println!("replay of {}: {what}: equals the run bit for bit (ride, fail-safe cycles, deadline misses of {})", args.run.display(), figures_path.display());
        println!(
            "wrote {} and timeline.png",
            out.join("summary.json").display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "replay of {}: {what}: DIFFERS from the run",
        args.run.display()
    );
    for d in differences.iter().take(12) {
        println!("  {d}");
    }
    println!("wrote {}", out.join("summary.json").display());
    Ok(ExitCode::from(1))
}

/// Whether `a` and `b` are one folder (both existing, or both named alike).
fn same_folder(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// Where the clock got in the way, and what it did to the car: misses,
/// overruns and fail-safe cycles per 100 ms, the currents applied, the roll angle.
fn draw_timeline(r: &replay::Replay, out: &std::path::Path) -> Result<()> {
    use skyloop_runtime::decisions::PlantDecision;
    const BIN: usize = 100;
    let per_bin = |flag: u32, label: &str| Series {
        label: label.into(),
        points: r
            .decisions
            .chunks(BIN)
            .enumerate()
            .map(|(i, c)| {
                (
                    (i * BIN) as f64 * 1e-3,
                    c.iter().filter(|d| d.has(flag)).count() as f64,
                )
            })
            .collect(),
    };
    let timing = [
        per_bin(PlantDecision::DEADLINE_MISS, "deadline misses"),
        per_bin(PlantDecision::OVERRUN, "overruns"),
        per_bin(PlantDecision::PLANT_FAILSAFE, "plant fail-safe"),
    ];
    let t = &r.trace;
    let every = (t.time_s.len() / 4000).max(1);
    let corner = |i: usize, label: &str| Series {
        label: label.into(),
        points: t
            .time_s
            .iter()
            .zip(&t.current_a)
            .step_by(every)
            .map(|(s, c)| (*s, c[i]))
            .collect(),
    };
    let currents = [
        corner(0, "front left"),
        corner(1, "front right"),
        corner(2, "rear left"),
        corner(3, "rear right"),
    ];
    let roll = [Series {
        label: "roll".into(),
        points: t
            .time_s
            .iter()
            .zip(&t.roll_rad)
            .step_by(every)
            .map(|(s, v)| (*s, *v))
            .collect(),
    }];
    plot::grid(
        out,
        &format!("replay of {}", r.summary.run),
        &[
            Panel {
                title: "what the clock decided (per 100 ms)",
                x_label: "time (s)",
                y_label: "cycles",
                series: &timing,
                ..Default::default()
            },
            Panel {
                title: "damper currents applied",
                x_label: "time (s)",
                y_label: "current (A)",
                series: &currents,
                ..Default::default()
            },
            Panel {
                title: "roll angle",
                x_label: "time (s)",
                y_label: "roll angle (rad)",
                series: &roll,
                ..Default::default()
            },
        ],
        1,
    )
}

//! The statistics of a sweep's seed groups as the terminal shows them.

use skyloop_core::numbers::significant;
use skyloop_suite::Group;

/// Prints every group's figures.
pub fn print(groups: &[Group]) {
    for g in groups {
        println!("statistics {}/{} {} over {} seeds (mean, sd, 95 % interval; change against passive on the same seeds):", g.suite, g.base, g.label, g.seeds);
        for f in &g.figures {
            let v = &f.value;
            let change = f
                .change_vs_passive
                .map(|c| {
                    format!(
                        "  {:+.1} % [{:+.1}, {:+.1}]",
                        c.mean * 100.0,
                        c.low * 100.0,
                        c.high * 100.0
                    )
                })
                .unwrap_or_default();
            println!(
                "    {:<28} {:>10} sd {:>9} [{}, {}]{change}",
                f.metric.trim_start_matches("ride."),
                significant(v.mean),
                significant(v.sd),
                significant(v.low),
                significant(v.high)
            );
        }
    }
}

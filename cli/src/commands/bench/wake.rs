//! The `wake` part, printed: alternating pairs of the plant node's realtime
//! run and cyclictest, with the median of the pairs' ratios and their spread.

use anyhow::Result;
use skyloop_bench::{median, wake};
use skyloop_runtime::timing::Stats;
use skyloop_schedule::Schedule;

use super::{ratio_row, BenchArgs};

pub(super) fn bench(args: &BenchArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let plant = schedule.realtime.plant;
    let (n, pairs) = (args.wake_cycles, args.wake_pairs as usize);
    let cpu = plant
        .cpu
        .map(|c| c.to_string())
        .unwrap_or_else(|| "any".into());
    println!(
        "wake-up latency of the plant node's own loop ({}, realtime, {n} cycles) against cyclictest -m -p {} -i {} -a {cpu}, {pairs} alternating pairs",
        schedule.name,
        plant.priority,
        plant.period_ns / 1000
    );
    let out = std::env::temp_dir().join(format!("skyloop-bench-wake-{}", std::process::id()));
    let bar = super::super::progress(2 * pairs as u64, "runs");
    let mut rows = Vec::new();
    for _ in 0..pairs {
        let ours = wake::plant_wake(
            &args.schedule,
            n as f64 * plant.period_ns as f64 * 1e-9,
            &out,
        )?;
        bar.inc(1);
        let base = wake::cyclictest(plant.period_ns, plant.priority, plant.cpu, n)?;
        bar.inc(1);
        rows.push((ours, base));
    }
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&out);
    for (k, (ours, base)) in rows.iter().enumerate() {
        ratio_row(&format!("  pair {}", k + 1), ours, base);
    }
    let spread = |f: fn(&Stats) -> f64| {
        let r: Vec<f64> = rows.iter().map(|(o, b)| f(o) / f(b).max(1e-9)).collect();
        let (lo, hi) = r
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(*x), b.max(*x))
            });
        (median(r), lo, hi)
    };
    let (m50, lo50, hi50) = spread(|s| s.p50);
    let (m99, lo99, hi99) = spread(|s| s.p99);
    println!("  plant node / cyclictest, median of the pairs' ratios: p50 {m50:.2}x (spread {lo50:.2}-{hi50:.2}), p99 {m99:.2}x (spread {lo99:.2}-{hi99:.2})");
    Ok(())
}

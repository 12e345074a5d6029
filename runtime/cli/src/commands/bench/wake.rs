//! The `wake` part: wake-up latency of the plant node's own loop (absolute
//! `clock_nanosleep`, SCHED_FIFO, mlockall) in realtime runs, against
//! `cyclictest` with the same period, priority and CPU, in alternating pairs.

use std::process::Command;

use anyhow::{bail, Context, Result};
use skyloop_runtime::schedule::Schedule;
use skyloop_runtime::timing::Stats;

use super::{median, ratio_row, BenchArgs};

/// cyclictest with the plant task's period, priority and CPU, for `cycles` cycles.
pub(super) fn cyclictest(period_ns: u64, priority: u8, cpu: Option<usize>, cycles: u64) -> Result<Stats> {
    let mut cmd = Command::new("cyclictest");
    cmd.args(["-m", "-p", &priority.to_string(), "-i", &(period_ns / 1000).to_string(), "-l", &cycles.to_string(), "-h", "20000", "-q"]);
    if let Some(c) = cpu {
        cmd.args(["-a", &c.to_string()]);
    }
    let out = match cmd.output() {
        Ok(o) if o.status.success() => o,
        Ok(o) => bail!("cyclictest failed ({}): {}", o.status, String::from_utf8_lossy(&o.stderr).trim()),
        Err(e) => bail!("cyclictest not found ({e}): install Debian's rt-tests (apt-get install rt-tests)"),
    };
    Ok(cyclictest_stats(&String::from_utf8_lossy(&out.stdout)))
}

/// The plant node's own wake-up latency in a realtime run of `schedule`, as users run it.
pub(super) fn plant_wake(schedule: &std::path::Path, duration_s: f64, out: &std::path::Path) -> Result<Stats> {
    let o = Command::new(std::env::current_exe()?)
        .arg("run")
        .arg(schedule)
        .args(["--mode", "realtime", "--duration-s", &duration_s.to_string(), "--set", "realtime.floor_s=0", "--out"])
        .arg(out)
        .output()
        .context("cannot start skyloop run")?;
    if !o.status.success() {
        bail!("the realtime run failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let w = &s["timing"]["wake_latency_us"];
    let f = |k: &str| w[k].as_f64().unwrap_or(f64::NAN);
    Ok(Stats { count: w["count"].as_u64().unwrap_or(0), mean: f("mean"), p50: f("p50"), p90: f("p90"), p99: f("p99"), p999: f("p999"), max: f("max") })
}

pub(super) fn bench(args: &BenchArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let plant = schedule.realtime.plant;
    let (n, pairs) = (args.wake_cycles, args.wake_pairs as usize);
    let cpu = plant.cpu.map(|c| c.to_string()).unwrap_or_else(|| "any".into());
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
        let ours = plant_wake(&args.schedule, n as f64 * plant.period_ns as f64 * 1e-9, &out)?;
        bar.inc(1);
        let base = cyclictest(plant.period_ns, plant.priority, plant.cpu, n)?;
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
        let (lo, hi) = r.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(*x), b.max(*x)));
        (median(r), lo, hi)
    };
    let (m50, lo50, hi50) = spread(|s| s.p50);
    let (m99, lo99, hi99) = spread(|s| s.p99);
    println!("  plant node / cyclictest, median of the pairs' ratios: p50 {m50:.2}x (spread {lo50:.2}-{hi50:.2}), p99 {m99:.2}x (spread {lo99:.2}-{hi99:.2})");
    Ok(())
}

/// Percentiles from cyclictest's `-h` histogram (one microsecond per bucket).
pub(super) fn cyclictest_stats(text: &str) -> Stats {
    let mut buckets: Vec<(u64, u64)> = Vec::new();
    let mut max = 0.0;
    for line in text.lines() {
        let mut it = line.split_whitespace();
        if let (Some(a), Some(b), None) = (it.next(), it.next(), it.next()) {
            if let (Ok(us), Ok(count)) = (a.parse::<u64>(), b.parse::<u64>()) {
                buckets.push((us, count));
            }
        }
        if let Some(v) = line.strip_prefix("# Max Latencies:") {
            max = v.trim().parse::<f64>().unwrap_or(0.0);
        }
    }
    let total: u64 = buckets.iter().map(|b| b.1).sum();
    let q = |p: f64| {
        let target = (p * total as f64).ceil() as u64;
        let mut acc = 0;
        for &(us, c) in &buckets {
            acc += c;
            if acc >= target.max(1) {
                return us as f64;
            }
        }
        max
    };
    let mean = buckets.iter().map(|&(us, c)| us as f64 * c as f64).sum::<f64>() / total.max(1) as f64;
    Stats { count: total, mean, p50: q(0.5), p90: q(0.9), p99: q(0.99), p999: q(0.999), max }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclictest_histograms_give_their_percentiles() {
        let text = "# Histogram\n000010 50\n000011 40\n000020 9\n000100 1\n# Max Latencies: 00100\n";
        let s = cyclictest_stats(text);
        assert_eq!((s.count, s.p50, s.p90, s.p99, s.max), (100, 10.0, 11.0, 20.0, 100.0));
    }
}

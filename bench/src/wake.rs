//! Wake-up latency: the plant node's own loop (absolute `clock_nanosleep`,
//! SCHED_FIFO, mlockall) in a realtime run as users make it, and `cyclictest`
//! with the same period, priority and CPU.

use std::process::Command;

use super::{fail, Result};
use skyloop_runtime::timing::Stats;

/// cyclictest with the plant task's period, priority and CPU, for `cycles` cycles.
pub fn cyclictest(period_ns: u64, priority: u8, cpu: Option<usize>, cycles: u64) -> Result<Stats> {
    let mut cmd = Command::new("cyclictest");
    cmd.args([
        "-m",
        "-p",
        &priority.to_string(),
        "-i",
        &(period_ns / 1000).to_string(),
        "-l",
        &cycles.to_string(),
        "-h",
        "20000",
        "-q",
    ]);
    if let Some(c) = cpu {
        cmd.args(["-a", &c.to_string()]);
    }
    let out = match cmd.output() {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            return Err(fail!(
                "cyclictest failed ({}): {}",
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            ))
        }
        Err(e) => {
            return Err(fail!(
                "cyclictest not found ({e}): install Debian's rt-tests (apt-get install rt-tests)"
            ))
        }
    };
    Ok(cyclictest_stats(&String::from_utf8_lossy(&out.stdout)))
}

/// The plant node's own wake-up latency in a realtime run of `schedule`, as users run it.
pub fn plant_wake(
    schedule: &std::path::Path,
    duration_s: f64,
    out: &std::path::Path,
) -> Result<Stats> {
    let o = Command::new(
        std::env::current_exe().map_err(|e| fail!("cannot find skyloop itself: {e}"))?,
    )
    .arg("run")
    .arg(schedule)
    .args([
        "--mode",
        "realtime",
        "--duration-s",
        &duration_s.to_string(),
        "--set",
        "realtime.floor_s=0",
        "--out",
    ])
    .arg(out)
    .output()
    .map_err(|e| fail!("cannot start skyloop run: {e}"))?;
    if !o.status.success() {
        return Err(fail!(
            "the realtime run failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let s = super::run_json(out, "summary.json")?;
    let w = &s["timing"]["wake_latency_us"];
    let f = |k: &str| w[k].as_f64().unwrap_or(f64::NAN);
    Ok(Stats {
        count: w["count"].as_u64().unwrap_or(0),
        mean: f("mean"),
        p50: f("p50"),
        p90: f("p90"),
        p99: f("p99"),
        p999: f("p999"),
        max: f("max"),
    })
}

/// Percentiles from cyclictest's `-h` histogram (one microsecond per bucket).
fn cyclictest_stats(text: &str) -> Stats {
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
    let mean = buckets
        .iter()
        .map(|&(us, c)| us as f64 * c as f64)
        .sum::<f64>()
        / total.max(1) as f64;
    Stats {
        count: total,
        mean,
        p50: q(0.5),
        p90: q(0.9),
        p99: q(0.99),
        p999: q(0.999),
        max,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclictest_histograms_give_their_percentiles() {
        let text =
            "# Histogram\n000010 50\n000011 40\n000020 9\n000100 1\n# Max Latencies: 00100\n";
        let s = cyclictest_stats(text);
        assert_eq!(
            (s.count, s.p50, s.p90, s.p99, s.max),
            (100, 10.0, 11.0, 20.0, 100.0)
        );
    }
}

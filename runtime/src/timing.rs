//! Timing statistics: hdrhistograms of nanosecond quantities, reported in
//! microseconds.

use hdrhistogram::Histogram;
use serde::Serialize;

/// A histogram of nanoseconds from 1 ns to 60 s at three significant digits.
/// Recording never allocates: values outside the range saturate.
#[derive(Debug, Clone)]
pub struct Hist(Histogram<u64>);

/// The printed and written figures of one histogram (us).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize, Default)]
pub struct Stats {
    /// Samples.
    pub count: u64,
    /// Mean.
    pub mean: f64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

impl Default for Hist {
    fn default() -> Self {
        Self::new()
    }
}

impl Hist {
    /// An empty histogram.
    pub fn new() -> Self {
        Hist(Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid histogram bounds"))
    }

    /// Records nanoseconds; negative values count as zero.
    #[inline]
    pub fn record_ns(&mut self, ns: i64) {
        self.0.saturating_record(ns.max(0) as u64);
    }

    /// Records a plain count (not time).
    #[inline]
    pub fn record_count(&mut self, n: u64) {
        self.0.saturating_record(n);
    }

    /// The figures, scaled by `scale` (1e-3 for ns to us, 1 for counts).
    pub fn stats_scaled(&self, scale: f64) -> Stats {
        let h = &self.0;
        if h.is_empty() {
            return Stats::default();
        }
        let q = |p: f64| h.value_at_quantile(p) as f64 * scale;
        Stats {
            count: h.len(),
            mean: h.mean() * scale,
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p999: q(0.999),
            max: h.max() as f64 * scale,
        }
    }

    /// The figures in microseconds.
    pub fn stats_us(&self) -> Stats {
        self.stats_scaled(1e-3)
    }

    /// Live 99th percentile (us).
    pub fn p99_us(&self) -> f64 {
        if self.0.is_empty() {
            0.0
        } else {
            self.0.value_at_quantile(0.99) as f64 * 1e-3
        }
    }
}

/// One line of the printed timing table.
pub fn table_row(name: &str, s: &Stats) -> String {
    format!(
        "{name:<28} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
        s.count, s.mean, s.p50, s.p90, s.p99, s.p999, s.max
    )
}

/// The header of the printed timing table.
pub fn table_header() -> String {
    format!(
        "{:<28} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "(us)", "count", "mean", "p50", "p90", "p99", "p99.9", "max"
    )
}

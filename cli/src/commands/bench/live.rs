//! The `live` and `xcp` parts, printed: the loop with a live viewer (and an
//! XCP master sampling every measurement each 1 ms) against none.

use anyhow::Result;
use skyloop_bench::live::watched_pairs;

use super::{setup, BenchArgs};

/// The median of `v` and its range, as `m (lo..hi)`.
fn spread(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    format!(
        "{:.2}x ({:.2}..{:.2})",
        v[v.len() / 2],
        v[0],
        v[v.len() - 1]
    )
}

/// Alternating pairs of 4 s realtime runs, without and with a viewer.
pub(super) fn bench(args: &BenchArgs) -> Result<()> {
    let n = args.live_pairs;
    println!("the live view's cost: {n} alternating pairs of 4 s realtime runs of {}, recording on, no viewer then a viewer subscribed to every topic", args.schedule.display());
    watched(args, false)
}

/// Rounds of the recorder's cost with and without DAQ, and cycles in each half.
const COST_ROUNDS: u64 = 7;
const COST_CYCLES: u64 = 300;

/// The recorder thread's cost per cycle of the largest DAQ set-ups the slave
/// accepts, beside the same cycle without DAQ; then alternating pairs of 4 s
/// realtime runs, without and with a viewer and an XCP master's DAQ.
pub(super) fn bench_xcp(args: &BenchArgs) -> Result<()> {
    use skyloop_bench::xcp_cost::{recorder_cost, Layout};
    println!("the XCP recorder's cost per cycle: {COST_ROUNDS} alternating rounds of {COST_CYCLES} cycles at 1 ms, DAQ running then stopped, of the largest set-ups the slave accepts (on the every-cycle event)");
    for layout in [Layout::WideOdts, Layout::CalibrationBytes] {
        let c = recorder_cost(layout, COST_ROUNDS, COST_CYCLES)?;
        println!("  {}:", layout.describe());
        super::ratio_row("    offer, DAQ / none", &c.daq, &c.none);
        println!(
            "    max {:.1} us vs {:.1} us; of the 1000 us period: {:.1} % at p99",
            c.daq.max,
            c.none.max,
            c.daq.p99 / 10.0
        );
        let p50 = spread(c.rounds.iter().map(|r| r.daq.p50 / r.none.p50).collect());
        let p99 = spread(c.rounds.iter().map(|r| r.daq.p99 / r.none.p99).collect());
        println!(
            "    per round, DAQ / none, median (range): p50 {p50}, p99 {p99}; {} DTOs sent, {} refused by the socket, {} received",
            c.dtos, c.dtos_dropped, c.received
        );
    }
    let n = args.live_pairs;
    println!(
        "XCP and the live view's cost: {n} alternating pairs of 4 s realtime runs of {}, recording on, none then a live viewer on every topic and an XCP master with all {} measurements on the 1 ms event",
        args.schedule.display(),
        skyloop_io::xcp::map::signals().len()
    );
    watched(args, true)
}

fn watched(args: &BenchArgs, xcp: bool) -> Result<()> {
    let n = args.live_pairs;
    let pairs = watched_pairs(&setup(args), n, 4.0, xcp)?;
    for (i, p) in pairs.iter().enumerate() {
        println!(
            "  pair {}: wake p50 {:>6.1} / {:>6.1} us, p99 {:>7.1} / {:>7.1} us, plant CPU {:>4.1} / {:>4.1} %  (none / viewed; {} messages to the viewer, {} DTOs to the XCP master)",
            i + 1,
            p.none.wake_p50_us,
            p.viewed.wake_p50_us,
            p.none.wake_p99_us,
            p.viewed.wake_p99_us,
            p.none.plant_cpu_pct,
            p.viewed.plant_cpu_pct,
            p.received,
            p.dtos
        );
    }
    let p50 = spread(
        pairs
            .iter()
            .map(|p| p.viewed.wake_p50_us / p.none.wake_p50_us)
            .collect(),
    );
    let p99 = spread(
        pairs
            .iter()
            .map(|p| p.viewed.wake_p99_us / p.none.wake_p99_us)
            .collect(),
    );
    let cpu = spread(
        pairs
            .iter()
            .map(|p| p.viewed.plant_cpu_pct / p.none.plant_cpu_pct)
            .collect(),
    );
    println!("  viewed / none, median (range): wake p50 {p50}, wake p99 {p99}, plant CPU share {cpu}; goal within 1.10x at p50");
    Ok(())
}

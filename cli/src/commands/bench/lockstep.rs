//! The `lockstep` part, printed: each recording variant in alternating rounds,
//! their medians, and the goals.

use anyhow::Result;
use skyloop_bench::lockstep::{lockstep_run, one_process_speed, LockstepRun};
use skyloop_bench::median;
use skyloop_schedule::Schedule;

use super::BenchArgs;

pub(super) fn bench(args: &BenchArgs) -> Result<()> {
    let schedule = Schedule::load(&args.schedule)?;
    let sim_s = schedule.duration_s;
    println!("lockstep throughput, {} ({sim_s} s simulated), the two-process run as `skyloop run --mode lockstep` makes it", schedule.name);
    let one_process = one_process_speed(&schedule)?;
    let out = std::env::temp_dir().join(format!("skyloop-bench-{}", std::process::id()));
    let variants: [(&str, &[&str]); 4] = [
        ("full, protobuf", &[]),
        ("full, json", &["record.encoding=\"json\""]),
        ("preview 100 Hz", &["record.mode=\"preview\""]),
        ("off", &["record.mode=\"off\""]),
    ];
    // Rounds of every variant in turn, so that the machine's drift falls on all alike.
    const ROUNDS: usize = 5;
    let mut runs: Vec<Vec<LockstepRun>> = variants.iter().map(|_| Vec::new()).collect();
    let bar = super::super::progress((ROUNDS * variants.len()) as u64, "runs");
    for _ in 0..ROUNDS {
        for (i, (_, v)) in variants.iter().enumerate() {
            runs[i].push(lockstep_run(&args.schedule, &out, v)?);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&out);
    println!(
        "  {:<16} {:>12} {:>12} {:>12} {:>12} {:>14}   (medians of {ROUNDS} alternating rounds)",
        "recording", "loop x real", "wall x real", "start-up ms", "shutdown ms", "kB per sim s"
    );
    for ((name, _), r) in variants.iter().zip(&runs) {
        let m = |f: fn(&LockstepRun) -> f64| median(r.iter().map(f).collect());
        println!(
            "  {name:<16} {:>12.0} {:>12.0} {:>12.1} {:>12.1} {:>14.0}",
            sim_s / m(|x| x.loop_s),
            sim_s / m(|x| x.wall_s),
            m(|x| x.startup_ms),
            m(|x| x.shutdown_ms),
            m(|x| x.bytes) / sim_s / 1e3
        );
    }
    println!("  one process, simulate: {one_process:.0}x real time (the loop without processes, transport or recording)");
    let full_wall = sim_s / median(runs[0].iter().map(|x| x.wall_s).collect());
    let full_loop = sim_s / median(runs[0].iter().map(|x| x.loop_s).collect());
    let kbps = median(runs[0].iter().map(|x| x.bytes).collect()) / sim_s / 1e3;
    let verdict = |ok: bool| if ok { "met" } else { "missed" };
    println!("  goal: full recording at least 100x real time: loop {} ({full_loop:.0}x), wall {} ({full_wall:.0}x)", verdict(full_loop >= 100.0), verdict(full_wall >= 100.0));
    println!(
        "  goal: full recording at most 150 kB per simulated second: {} ({kbps:.0} kB)",
        verdict(kbps <= 150.0)
    );
    let (up, down) = (
        median(runs[0].iter().map(|x| x.startup_ms).collect()),
        median(runs[0].iter().map(|x| x.shutdown_ms).collect()),
    );
    println!(
        "  goal: start-up and shutdown under 100 ms each: {} ({up:.0} ms, {down:.0} ms)",
        verdict(up < 100.0 && down < 100.0)
    );
    Ok(())
}

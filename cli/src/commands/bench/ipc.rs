//! The `ipc` part, printed.

use anyhow::Result;
use skyloop_bench::ipc::{round_trips_shm, trigger_runs, SHM_BYTES};

use super::{ratio_row, setup, stats_line, BenchArgs};

/// The shared-memory round trip against raw iceoryx2, then the trigger runs.
pub(super) fn bench(args: &BenchArgs) -> Result<()> {
    let n = args.round_trips;
    println!("round trip over shared memory, {n} trips, two busy-polling processes, {} B out and {} B back", SHM_BYTES.0, SHM_BYTES.1);
    let p = round_trips_shm(&setup(args), n)?;
    println!("  skyloop services: {}", stats_line(&p.ours));
    println!("  raw iceoryx2:     {}", stats_line(&p.raw));
    ratio_row("  round trip, skyloop / raw", &p.ours, &p.raw);
    println!(
        "end to end, frame publication to command take-up, in 5 s realtime runs of {}",
        args.schedule.display()
    );
    let runs = trigger_runs(&setup(args))?;
    for r in &runs {
        println!(
            "  {:<30} e2e p50 {:>7.1} us  p99 {:>7.1} us   controller exec p99 {:.1} us   CPU: plant {:.0} %, controller {:.0} %",
            r.name, r.e2e_p50_us, r.e2e_p99_us, r.controller_exec_p99_us, r.plant_cpu_pct, r.controller_cpu_pct
        );
    }
    let frame = &runs[1];
    let bound = 3.0 * (p.raw.p99 + frame.controller_exec_p99_us);
    println!(
        "  goal: frame-triggered e2e p99 within 3x (raw round trip p99 {:.1} us + controller exec p99 {:.1} us) = {bound:.1} us: {} ({:.1} us)",
        p.raw.p99,
        frame.controller_exec_p99_us,
        if frame.e2e_p99_us <= bound { "met" } else { "missed" },
        frame.e2e_p99_us
    );
    Ok(())
}

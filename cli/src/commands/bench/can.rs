//! The `can` part, printed.

use anyhow::Result;
use skyloop_bench::can::{can_shape, round_trips_can};
use skyloop_schedule::Schedule;

use super::{ratio_row, setup, stats_line, BenchArgs};

/// skyloop's CAN frames against raw CAN_RAW on `--can-iface`.
pub(super) fn bench(args: &BenchArgs) -> Result<()> {
    let shape = can_shape(&Schedule::load(&args.schedule)?);
    let n = args.round_trips;
    let place = if std::env::var_os("SKYLOOP_IN_VM").is_some() {
        "in the qemu guest (software emulation)"
    } else {
        "on this host"
    };
    println!(
        "CAN round trip on {} {place}, {n} trips: {} x {} B out, 1 x {} B back",
        args.can_iface, shape.frames, shape.bytes, shape.bytes
    );
    let p = round_trips_can(&setup(args), n)?;
    println!("  skyloop frames:   {}", stats_line(&p.ours));
    println!("  raw CAN_RAW echo: {}", stats_line(&p.raw));
    ratio_row("  CAN round trip, skyloop / raw", &p.ours, &p.raw);
    Ok(())
}

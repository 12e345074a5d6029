//! The ECU's calibration is its own: a controller whose damper map is 20 % off
//! the car's damper still controls the car, well ahead of the passive one.

use std::path::Path;

use skyloop_runtime::closed_loop::simulate;
use skyloop_runtime::ride::Ride;
use skyloop_schedule::{ControllerKind, Schedule};

fn wk(s: &Schedule, kind: ControllerKind) -> f64 {
    Ride::of(&simulate(s, kind, None).unwrap(), 1e-3).body_accel_wk_rms_mps2
}

#[test]
fn a_damper_map_20_percent_off_still_controls_the_car() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/ride_grade_b_80kmh.toml");
    let exact = Schedule::load(&path).expect("the shipped schedule loads");
    let passive = wk(&exact, ControllerKind::Passive);
    for kind in [ControllerKind::Skyhook, ControllerKind::NnPid] {
        let on = wk(&exact, kind);
        for factor in [0.8, 1.2] {
            let mut off = exact.clone();
            off.calibration = exact.calibration.with_damper_scaled(factor);
            let w = wk(&off, kind);
            eprintln!(
                "{}: Wk {w:.4} m/s^2 with the damper map x{factor}, {on:.4} calibrated, passive {passive:.4} ({:+.1} % against passive)",
                kind.name(),
                100.0 * (w / passive - 1.0)
            );
            assert!(
                w < 0.92 * passive,
                "{}: x{factor} map gives Wk {w}, passive {passive}",
                kind.name()
            );
            assert!(
                (w / on - 1.0).abs() < 0.10,
                "{}: x{factor} map gives Wk {w}, calibrated {on}",
                kind.name()
            );
        }
    }
}

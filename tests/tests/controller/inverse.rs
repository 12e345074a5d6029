//! The inverse damper map against the forward model: a round trip.

use skyloop_controller::inverse::InverseDamper;
use skyloop_tests::{ecu_calibration_for, spencer, table1};

#[test]
fn inverse_then_forward_returns_the_requested_force() {
    for mr in [table1(), spencer()] {
        let p = ecu_calibration_for(&mr).damper;
        let mut inv = InverseDamper::new(p, 1e-3);
        let mut checked = 0;
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            // A drive with hysteresis history: 20 mm at 1.3 Hz plus 3 mm at 11 Hz.
            let x = 0.02 * (8.17 * t).sin() + 0.003 * (69.1 * t).sin();
            let v = 0.02 * 8.17 * (8.17 * t).cos() + 0.003 * 69.1 * (69.1 * t).cos();
            let i_hist = 0.5 + 0.4 * (3.0 * t).sin();
            inv.observe(x, v, i_hist);
            if k % 10 != 0 {
                continue;
            }
            let lo = inv.predict_force_n(x, v, 0.0);
            let hi = inv.predict_force_n(x, v, p.current_max_a);
            for frac in [0.1, 0.35, 0.6, 0.9] {
                let want = lo + frac * (hi - lo);
                let i = inv.current_for_a(want, x, v);
                let got = inv.predict_force_n(x, v, i);
                assert!(
                    (got - want).abs() < 1e-3 * (hi - lo).abs().max(1.0),
                    "want {want} got {got} at {i} A"
                );
                checked += 1;
            }
            // Beyond reach: the nearest end of the current range.
            let beyond = if hi > lo { hi + 1000.0 } else { hi - 1000.0 };
            assert_eq!(inv.current_for_a(beyond, x, v), p.current_max_a);
            let wrong_side = if hi > lo { lo - 1000.0 } else { lo + 1000.0 };
            assert_eq!(inv.current_for_a(wrong_side, x, v), 0.0);
        }
        assert!(checked > 1000);
    }
}

/// The ECU's damper model is its own code: checked here against the plant's
/// Spencer damper integrated ten times finer, on the same drive, both dampers.
#[test]
fn ecu_damper_map_follows_the_plant_damper_integrated_finer() {
    use skyloop_plant::damper::{MrState, MrStepper};
    for mr in [table1(), spencer()] {
        let map = ecu_calibration_for(&mr).damper;
        let mut ecu = skyloop_controller::damper_map::DamperModelState::default();
        let fine = MrStepper::new(&mr, 1e-4);
        let mut plant = MrState::at_rest(&mr, 0.0);
        let (mut worst, mut peak) = (0.0f64, 0.0f64);
        for k in 0..3000 {
            let i_cmd = 0.2 + 0.8 * (k as f64 * 2e-3).sin().abs();
            let mut f_plant = 0.0;
            for j in 1..=10 {
                let t = k as f64 * 1e-3 + j as f64 * 1e-4;
                let x = 0.02 * (8.17 * t).sin();
                let v = 0.02 * 8.17 * (8.17 * t).cos();
                f_plant = fine.advance(&mr, &mut plant, x, v, i_cmd) + mr.k1_n_per_m * mr.x0_m;
            }
            let t = (k + 1) as f64 * 1e-3;
            let f_ecu = map.advance(
                &mut ecu,
                1e-3,
                0.02 * (8.17 * t).sin(),
                0.02 * 8.17 * (8.17 * t).cos(),
                i_cmd,
            );
            if k > 500 {
                worst = worst.max((f_ecu - f_plant).abs());
                peak = peak.max(f_plant.abs());
            }
        }
        eprintln!("ECU damper map vs plant at 0.1 ms: worst {worst:.1} N of {peak:.0} N peak");
        assert!(
            worst < 0.08 * peak,
            "ECU model off the plant's by {worst} N of {peak} N peak"
        );
    }
}

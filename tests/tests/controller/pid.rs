//! The incremental PID against sequences computed by hand.

use skyloop_controller::pid::{Gains, IncrementalPid};

#[test]
fn incremental_pid_follows_the_hand_computed_sequence() {
    // Kp = 2, Ki = 10 /s, Kd = 0.01 s, dt = 0.1 s, errors 1, 1, 0.5, -1:
    //   k=0: du = 2(1-0) + 10*0.1*1 + 0.01(1-0+0)/0.1 = 2 + 1 + 0.1   = 3.1,  u = 3.1
    //   k=1: du = 2(0)   + 1        + 0.01(1-2+0)/0.1 = 0 + 1 - 0.1   = 0.9,  u = 4.0
    //   k=2: du = 2(-0.5)+ 0.5      + 0.01(0.5-2+1)/0.1 = -1+0.5-0.05 = -0.55, u = 3.45
    //   k=3: du = 2(-1.5)+ -1       + 0.01(-1-1+1)/0.1 = -3-1-0.1     = -4.1, u = -0.65
    let g = Gains {
        kp: 2.0,
        ki: 10.0,
        kd: 0.01,
    };
    let mut pid = IncrementalPid::new(0.1, -100.0, 100.0);
    let expected = [3.1, 4.0, 3.45, -0.65];
    for (e, want) in [1.0, 1.0, 0.5, -1.0].iter().zip(expected) {
        let u = pid.step(g, *e);
        assert!((u - want).abs() < 1e-12, "{u} vs {want}");
    }
}

#[test]
fn clamped_output_does_not_wind_up() {
    // A long positive error drives the output to its limit; one sample of negative
    // error must move it off the limit at once.
    let g = Gains {
        kp: 0.0,
        ki: 10.0,
        kd: 0.0,
    };
    let mut pid = IncrementalPid::new(0.01, -1.0, 1.0);
    for _ in 0..10_000 {
        pid.step(g, 1.0);
    }
    assert_eq!(pid.output(), 1.0);
    let u = pid.step(g, -1.0);
    assert!(
        (u - 0.9).abs() < 1e-12,
        "{u}: left the limit by Ki dt e = 0.1"
    );
}

#[test]
fn tuned_form_equals_eq_10_for_constant_gains_and_does_not_drift() {
    let g = Gains {
        kp: 1.5,
        ki: 4.0,
        kd: 0.02,
    };
    let mut a = IncrementalPid::new(0.001, -1e9, 1e9);
    let mut b = IncrementalPid::new(0.001, -1e9, 1e9);
    for k in 0..5000 {
        let e = (k as f64 * 0.01).sin() + 0.3 * (k as f64 * 0.13).cos();
        let ua = a.step(g, e);
        let ub = b.step_tuned(g, e);
        assert!(
            (ua - ub).abs() < 1e-9 * ua.abs().max(1.0),
            "k {k}: {ua} vs {ub}"
        );
    }
    // With Kp switching every sample and a zero-mean error, the tuned form stays
    // at Kp e while the pure velocity form drifts away.
    let mut v = IncrementalPid::new(0.001, -1e9, 1e9);
    let mut t = IncrementalPid::new(0.001, -1e9, 1e9);
    let (mut uv, mut ut) = (0.0, 0.0);
    for k in 0..10_000 {
        let e = if k % 2 == 0 { 1.0 } else { -1.0 };
        let kp = if k % 2 == 0 { 2.0 } else { 1.0 };
        uv = v.step(
            Gains {
                kp,
                ki: 0.0,
                kd: 0.0,
            },
            e,
        );
        ut = t.step_tuned(
            Gains {
                kp,
                ki: 0.0,
                kd: 0.0,
            },
            e,
        );
    }
    assert_eq!(ut, -1.0);
    assert!(uv.abs() > 1000.0, "the velocity form drifts: {uv}");
}

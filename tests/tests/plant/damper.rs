//! The MR damper against an independent RK4 integration of the paper's Eq. 7, and
//! the properties a damper must have: monotonic in current, hysteretic, finite.

use skyloop_plant::damper::{BenchSample, MrParams, MrState, MrStepper, SineBench};
use skyloop_tests::{spencer, table1};

/// Eq. 7 integrated by classic RK4 at `h_s`, with the sine motion evaluated exactly;
/// written from the paper, not from the plant's code.
fn reference(
    p: &MrParams,
    current_a: f64,
    amp: f64,
    f_hz: f64,
    t_end_s: f64,
    h_s: f64,
) -> Vec<(f64, f64)> {
    let w = 2.0 * std::f64::consts::PI * f_hz;
    let motion = |t: f64| (amp * (w * t).sin(), amp * w * (w * t).cos());
    let deriv = |t: f64, s: [f64; 3]| -> ([f64; 3], f64) {
        let (x, v) = motion(t);
        let [y, z, i] = s;
        let (alpha, c0, c1) = (
            p.alpha_n_per_m.eval(i),
            p.c0_ns_per_m.eval(i),
            p.c1_ns_per_m.eval(i),
        );
        let y_dot = (alpha * z + c0 * v + p.k0_n_per_m * (x - y)) / (c0 + c1);
        let u = v - y_dot;
        let z_dot = -p.gamma_per_m2 * u.abs() * z * z.abs().powf(p.n - 1.0)
            - p.beta_per_m2 * u * z.abs().powf(p.n)
            + p.a * u;
        let i_dot = -p.eta_per_s * (i - current_a);
        (
            [y_dot, z_dot, i_dot],
            c1 * y_dot + p.k1_n_per_m * (x - p.x0_m),
        )
    };
    let mut s = [0.0, 0.0, current_a];
    let steps_per_ms = (1e-3 / h_s).round() as usize;
    let mut out = vec![(0.0, deriv(0.0, s).1)];
    let mut t = 0.0;
    while t < t_end_s - 1e-12 {
        for _ in 0..steps_per_ms {
            let add = |a: [f64; 3], k: [f64; 3], c: f64| {
                [a[0] + c * k[0], a[1] + c * k[1], a[2] + c * k[2]]
            };
            let (k1, _) = deriv(t, s);
            let (k2, _) = deriv(t + 0.5 * h_s, add(s, k1, 0.5 * h_s));
            let (k3, _) = deriv(t + 0.5 * h_s, add(s, k2, 0.5 * h_s));
            let (k4, _) = deriv(t + h_s, add(s, k3, h_s));
            for j in 0..3 {
                s[j] += h_s / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
            t += h_s;
        }
        out.push((t, deriv(t, s).1));
    }
    out
}

fn bench(
    p: &MrParams,
    current_a: f64,
    amp: f64,
    f_hz: f64,
    cycles: f64,
    substeps: u32,
) -> Vec<BenchSample> {
    let b = SineBench {
        amplitude_m: amp,
        frequency_hz: f_hz,
        cycles,
        sample_period_s: 1e-3,
        substeps,
    };
    let mut v = Vec::new();
    b.run(p, current_a, |s| v.push(s));
    v
}

/// Largest force error over the run, relative to the largest force.
fn worst_error(p: &MrParams, current_a: f64, amp: f64, f_hz: f64, cycles: f64) -> f64 {
    let ours = bench(p, current_a, amp, f_hz, cycles, 10);
    let t_end = ours.last().unwrap().t_s;
    let refs = reference(p, current_a, amp, f_hz, t_end, 1e-6);
    assert_eq!(ours.len(), refs.len());
    let peak = refs.iter().map(|r| r.1.abs()).fold(0.0, f64::max);
    // Skip the first 5 ms: the yield builds up within a couple of milliseconds from
    // z = 0, and any 1 ms sampled model lags there by construction.
    let e = ours
        .iter()
        .zip(&refs)
        .skip(5)
        .map(|(a, r)| (a.force_n - r.1).abs() / peak)
        .fold(0.0, f64::max);
    eprintln!(
        "damper vs RK4: {current_a} A, {amp} m, {f_hz} Hz: worst error {:.3} % of {peak:.0} N",
        e * 100.0
    );
    e
}

#[test]
fn paper_bench_matches_rk4_reference_within_half_a_percent() {
    for p in [table1(), spencer()] {
        for current_a in [0.0, 1.0, 2.0] {
            let e = worst_error(&p, current_a, 0.03, 0.3, 1.0);
            assert!(
                e < 0.005,
                "current {current_a} A: worst error {:.3} % of peak force",
                e * 100.0
            );
        }
    }
}

#[test]
fn fast_stroke_matches_rk4_reference_within_5_percent() {
    // 10 mm at 8 Hz: 0.5 m/s, where z is stiffest relative to the 100 us substep.
    for p in [table1(), spencer()] {
        let e = worst_error(&p, p.current_max_a, 0.01, 8.0, 2.0);
        assert!(e < 0.05, "worst error {:.3} % of peak force", e * 100.0);
    }
}

/// Force after a constant-velocity stroke of 40 ms from rest.
fn stroke_force(p: &MrParams, current_a: f64, v_mps: f64) -> f64 {
    let stepper = MrStepper::new(p, 1e-4);
    let mut s = MrState::at_rest(p, current_a);
    let mut f = 0.0;
    for k in 1..=400 {
        let t = k as f64 * 1e-4;
        f = stepper.advance(p, &mut s, v_mps * t, v_mps, current_a);
    }
    f - p.k1_n_per_m * (v_mps * 0.04 - p.x0_m)
}

#[test]
fn force_rises_with_current_at_every_velocity() {
    for p in [table1(), spencer()] {
        for v in [0.01, 0.05, 0.2, 0.5, 1.0, 2.0] {
            let mut last = f64::NEG_INFINITY;
            for k in 0..=20 {
                let i = p.current_max_a * k as f64 / 20.0;
                let f = stroke_force(&p, i, v);
                assert!(
                    f > last,
                    "v = {v} m/s: force {f} N at {i} A is not above {last} N"
                );
                last = f;
                let g = stroke_force(&p, i, -v);
                assert!(
                    g < -0.0,
                    "v = -{v} m/s: force {g} N at {i} A should resist extension"
                );
            }
        }
    }
}

#[test]
fn force_displacement_loop_is_hysteretic() {
    for p in [table1(), spencer()] {
        for current_a in [0.0, 1.0, p.current_max_a] {
            // The accumulator term k1 (x - x0) is a spring, not hysteresis: take it out.
            let s: Vec<BenchSample> = bench(&p, current_a, 0.03, 0.3, 2.0, 10)
                .into_iter()
                .map(|s| BenchSample {
                    force_n: s.force_n - p.k1_n_per_m * (s.x_m - p.x0_m),
                    ..s
                })
                .collect();
            let last_cycle = &s[s.len() - 3334..];
            // Energy dissipated per cycle: the loop's area, positive for a damper.
            let area: f64 = last_cycle
                .windows(2)
                .map(|w| 0.5 * (w[0].force_n + w[1].force_n) * (w[1].x_m - w[0].x_m))
                .sum();
            assert!(area > 0.0, "loop area {area} J at {current_a} A");
            // At the stroke ends the velocity is zero but the force is not: it keeps
            // the sign of the motion that just ended (the F-v loop's width).
            let at_top = last_cycle
                .iter()
                .max_by(|a, b| a.x_m.total_cmp(&b.x_m))
                .unwrap();
            let at_bottom = last_cycle
                .iter()
                .min_by(|a, b| a.x_m.total_cmp(&b.x_m))
                .unwrap();
            assert!(
                at_top.force_n > 0.0 && at_bottom.force_n < 0.0,
                "{current_a} A: {at_top:?} {at_bottom:?}"
            );
        }
        // More current, more energy per cycle (paper Fig. 5).
        let area_at = |i: f64| {
            let s = bench(&p, i, 0.03, 0.3, 1.0, 10);
            s.windows(2)
                .map(|w| 0.5 * (w[0].force_n + w[1].force_n) * (w[1].x_m - w[0].x_m))
                .sum::<f64>()
        };
        assert!(area_at(p.current_max_a) > 3.0 * area_at(0.0));
    }
}

#[test]
fn force_stays_finite_up_to_2_mps_at_every_current() {
    // 50 mm at 6.37 Hz peaks at 2.0 m/s; also with a single substep per 1 ms.
    let f_hz = 2.0 / (2.0 * std::f64::consts::PI * 0.05);
    for p in [table1(), spencer()] {
        let z_max = p.z_max_m();
        for k in 0..=10 {
            let i = p.current_max_a * k as f64 / 10.0;
            // A bound from Eq. 7: |F| <= alpha z_max + c0 |v| + k0 |x - y| + k1 |x - x0|, with |x - y| bounded
            // loosely by the stroke plus the damper's own y excursion.
            let bound = p.alpha_n_per_m.eval(i) * z_max * 1.01
                + p.c0_ns_per_m.eval(i) * 2.0
                + p.k0_n_per_m * 1.0
                + p.k1_n_per_m * (0.05 + p.x0_m.abs());
            for substeps in [1, 10] {
                for s in bench(&p, i, 0.05, f_hz, 3.0, substeps) {
                    assert!(s.force_n.is_finite(), "{i} A, {substeps} substeps: {s:?}");
                    assert!(
                        s.force_n.abs() <= bound,
                        "{i} A, {substeps} substeps: {} N above {bound} N",
                        s.force_n
                    );
                }
            }
        }
    }
}

#[test]
fn command_is_clamped_and_current_lags_with_eta() {
    let p = table1();
    let stepper = MrStepper::new(&p, 1e-4);
    let mut s = MrState::at_rest(&p, 0.0);
    // A step to 5 A is clamped to current_max_a; after one time constant 63.2 % is reached.
    let tau_s = 1.0 / p.eta_per_s;
    let steps = (tau_s / 1e-4).round() as usize;
    for _ in 0..steps {
        stepper.advance(&p, &mut s, 0.0, 0.0, 5.0);
    }
    let expected = p.current_max_a * (1.0 - (-(steps as f64 * 1e-4) / tau_s).exp());
    assert!(
        (s.current_eff_a - expected).abs() < 1e-9,
        "{} vs {expected}",
        s.current_eff_a
    );
    stepper.advance(&p, &mut s, 0.0, 0.0, f64::NAN);
    assert!(s.current_eff_a < expected, "NaN commands zero current");
    // A negative command is clamped to 0 A: over 40 time constants the current
    // decays to nothing (e^-40 of its start) and never below 0. Without the
    // clamp it would settle at -3 A within a few. (The lag's exact update
    // reaches a subnormal fixed point, not 0.0 itself.)
    for _ in 0..40 * steps {
        stepper.advance(&p, &mut s, 0.0, 0.0, -3.0);
        assert!(
            s.current_eff_a >= 0.0,
            "{} A under a -3 A command",
            s.current_eff_a
        );
    }
    assert!(
        s.current_eff_a < 1e-15,
        "the current settles at 0 A, got {}",
        s.current_eff_a
    );
}

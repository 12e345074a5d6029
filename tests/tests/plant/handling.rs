//! Handling: the two-track model on Magic Formula tyres against references it
//! does not compute itself. The tyre's published PAC2002 formula is written out
//! here again from the coefficients of `plant/params/light_bus.toml`, and the
//! closed forms are the linear single-track model's.

use skyloop_plant::damper::Damper;
use skyloop_plant::manoeuvre::Manoeuvre;
use skyloop_plant::road::Surface;
use skyloop_plant::vehicle::{IntegrationParams, Plant, State};
use skyloop_plant::vehicle_params::{LateralModel, VehicleParams};
use skyloop_tests::{light_bus, table1};

use crate::vehicle::{run, scenario, undamped};

const G: f64 = 9.80665;

/// PAC2002 cornering stiffness of the 225/75 R16 tyre (Chrono's UAZBUS .tir):
/// `PKY1 Fz0 sin(2 atan(Fz / (PKY2 Fz0)))`, `Fz0 = FNOMIN LFZO`.
fn ky_published(fz_n: f64) -> f64 {
    let fz0 = 4000.0 * 1.449275362;
    19.797 * fz0 * (2.0 * (fz_n / (1.7999 * fz0)).atan()).sin()
}

/// Static tyre load of a front and of a rear corner (N), by the lever rule.
fn static_loads_n(v: &VehicleParams) -> (f64, f64) {
    let (a, b) = (v.cg_to_front_axle_m, v.cg_to_rear_axle_m);
    let l = a + b;
    (
        0.5 * v.sprung_mass_kg * G * b / l + v.front.unsprung_mass_kg * G,
        0.5 * v.sprung_mass_kg * G * a / l + v.rear.unsprung_mass_kg * G,
    )
}

/// Axle cornering stiffness with the outer and inner corner loads given (N/rad);
/// `tyres` per corner share the corner's load.
fn axle_stiffness(outer_n: f64, inner_n: f64, tyres: f64) -> f64 {
    tyres * (ky_published(outer_n / tyres) + ky_published(inner_n / tyres))
}

/// Steady yaw rate after holding `steer_rad` at `speed_mps`, with the final state.
fn steady(plant: &Plant, speed_mps: f64, steer_rad: f64, current_a: f64) -> State {
    let v = plant.vehicle;
    let man = Manoeuvre::StepSteer {
        amplitude_rad: steer_rad,
        start_s: 0.5,
        ramp_s: 2.0,
    };
    let sc = scenario(&v, Surface::Flat, speed_mps, man);
    let mut s = plant.static_equilibrium(current_a);
    run(plant, &sc, &mut s, 12.0, current_a, |_, _| {});
    s
}

#[test]
fn cornering_stiffness_against_load_follows_the_published_curve() {
    // The slope at zero slip of the tyre skyloop builds from the parameter file,
    // against the curve of the published coefficients, 1 to 9 kN, and against
    // values of that curve evaluated separately (Python, the same formula).
    let t = light_bus().tyre;
    let table = [
        (1000.0, 21797.7),
        (3000.0, 60954.8),
        (5000.0, 89449.5),
        (7000.0, 106191.8),
        (9000.0, 113521.9),
    ];
    for (fz, ky_table) in table {
        let h = 1e-5;
        let slope = (t.lateral_force_n(h, fz) - t.lateral_force_n(-h, fz)) / (2.0 * h);
        eprintln!(
            "Fz {fz:.0} N: slope {slope:.1} N/rad, published curve {:.1}",
            ky_published(fz)
        );
        assert!(
            (slope - ky_published(fz)).abs() < 1e-4 * ky_table,
            "{fz} N: {slope} vs {}",
            ky_published(fz)
        );
        assert!((slope - ky_table).abs() < 1e-4 * ky_table);
    }
    // It peaks at PKY2 Fz0 with the value PKY1 Fz0.
    let fz0 = 4000.0 * 1.449275362;
    assert!(
        (t.cornering_stiffness_n_per_rad(1.7999 * fz0) - 19.797 * fz0).abs() < 1e-6 * 19.797 * fz0
    );
}

#[test]
fn small_slip_two_track_matches_the_single_track_yaw_gain() {
    // At 0.002 rad of steer the lateral acceleration stays under 0.3 m/s^2:
    // the tyres are linear and the load transfer is too small to matter, so the
    // two-track model must give the closed form r = u delta / (L + K u^2),
    // K = (m / L) (b / Cf - a / Cr), with the axle stiffnesses at static load.
    let v = light_bus();
    assert_eq!(v.lateral_model, LateralModel::TwoTrack);
    let plant = Plant::passive(v, IntegrationParams::default());
    let (front_n, rear_n) = static_loads_n(&v);
    let cf = axle_stiffness(front_n, front_n, v.front.tyres_per_corner as f64);
    let cr = axle_stiffness(rear_n, rear_n, v.rear.tyres_per_corner as f64);
    let m = v.total_mass_kg();
    let (a, b, l) = (v.cg_to_front_axle_m, v.cg_to_rear_axle_m, v.wheelbase_m());
    let k_us = m / l * (b / cf - a / cr);
    assert!(k_us > 0.0, "the light bus understeers");
    let delta = 0.002;
    for kmh in [30.0, 50.0, 80.0, 110.0] {
        let u = kmh / 3.6;
        let s = steady(&plant, u, delta, 0.0);
        let r_closed = u * delta / (l + k_us * u * u);
        let r = s.yaw_rate_radps;
        eprintln!(
            "{kmh} km/h: yaw gain {:.5} 1/s, closed form {:.5} ({:+.3} %)",
            r / delta,
            r_closed / delta,
            (r / r_closed - 1.0) * 100.0
        );
        assert!(
            (r - r_closed).abs() < 0.01 * r_closed,
            "{kmh} km/h: yaw rate {r} vs closed form {r_closed}"
        );
    }
}

/// Roll angle and each axle's lateral load transfer (N, outer minus inner over
/// two) in steady cornering at `ay` by hand: the roll moment `m_s h (a_y + g phi)`
/// goes through each axle's suspension (springs and bar) in series with its
/// tyres, and each axle's `F_y h_rc` through its links straight to its tyres.
fn loaded_state_by_hand(v: &VehicleParams, ay: f64) -> (f64, [f64; 2]) {
    let (a, b, l) = (v.cg_to_front_axle_m, v.cg_to_rear_axle_m, v.wheelbase_m());
    let m = v.total_mass_kg();
    let h = v.cg_height_m - v.roll_axis_height_m;
    let axles = [v.front, v.rear];
    let fy = [m * ay * b / l, m * ay * a / l];
    let m_geo = [fy[0] * v.roll_axis_height_m, fy[1] * v.roll_axis_height_m];
    let k_susp = axles.map(|x| {
        x.track_m * x.track_m * (x.spring_rate_n_per_m / 2.0 + x.anti_roll_bar_rate_n_per_m)
    });
    let k_tyre = axles.map(|x| x.track_m * x.track_m * x.tyre_stiffness_n_per_m / 2.0);
    let k_ser = [0, 1].map(|i| 1.0 / (1.0 / k_susp[i] + 1.0 / k_tyre[i]));
    let phi = (v.sprung_mass_kg * h * ay
        + k_ser[0] * m_geo[0] / k_tyre[0]
        + k_ser[1] * m_geo[1] / k_tyre[1])
        / (k_ser[0] + k_ser[1] - v.sprung_mass_kg * G * h);
    let transfer = [0, 1].map(|i| {
        let m_el = k_ser[i] * (phi - m_geo[i] / k_tyre[i]);
        (m_el + m_geo[i]) / axles[i].track_m
    });
    (phi, transfer)
}

#[test]
fn single_track_option_matches_its_closed_form() {
    // The bicycle model kept for comparison is linear: at 0.02 rad and 50 km/h
    // (about 1 m/s^2) it must still be the closed form, to 0.5 %.
    let mut v = light_bus();
    v.lateral_model = LateralModel::SingleTrack;
    let plant = Plant::passive(v, IntegrationParams::default());
    let (front_n, rear_n) = static_loads_n(&v);
    let cf = axle_stiffness(front_n, front_n, v.front.tyres_per_corner as f64);
    let cr = axle_stiffness(rear_n, rear_n, v.rear.tyres_per_corner as f64);
    let (a, b, l) = (v.cg_to_front_axle_m, v.cg_to_rear_axle_m, v.wheelbase_m());
    let k_us = v.total_mass_kg() / l * (b / cf - a / cr);
    let (u, delta) = (50.0 / 3.6, 0.02);
    let r = steady(&plant, u, delta, 0.0).yaw_rate_radps;
    let r_closed = u * delta / (l + k_us * u * u);
    eprintln!("single track: yaw rate {r:.6} rad/s, closed form {r_closed:.6}");
    assert!((r - r_closed).abs() < 0.005 * r_closed);
}

#[test]
fn steady_cornering_rolls_the_body_as_the_roll_stiffnesses_say() {
    // 0.02 rad at 50 km/h, about 1 m/s^2: the roll angle against the hand
    // calculation, with the geometric transfer through the links included.
    let v = light_bus();
    let plant = Plant::passive(v, IntegrationParams::default());
    let s = steady(&plant, 50.0 / 3.6, 0.02, 0.0);
    let ay = s.out.lateral_accel_mps2;
    assert!(
        (ay - 50.0 / 3.6 * s.yaw_rate_radps).abs() < 0.005 * ay,
        "steady a_y = u r"
    );
    let (phi, transfer) = loaded_state_by_hand(&v, ay);
    eprintln!(
        "a_y {ay:.3} m/s^2: roll {:.6} rad, by hand {phi:.6}",
        s.roll_rad
    );
    // Left turn, body rolls to the right: left side up, positive.
    assert!(s.yaw_rate_radps > 0.0 && s.roll_rad > 0.0);
    // Stated tolerance 3 %: the hand calculation is linear in the angles and
    // leaves out the body's slight pitch warp between the two axles.
    assert!(
        (s.roll_rad - phi).abs() < 0.03 * phi,
        "roll {} vs {phi}",
        s.roll_rad
    );
    for (axle, left) in [(0, 0), (1, 2)] {
        let sim = 0.5 * (s.out.tyre_force_n[left + 1] - s.out.tyre_force_n[left]);
        eprintln!(
            "axle {axle}: load transfer {sim:.1} N, by hand {:.1} N",
            transfer[axle]
        );
        assert!((sim - transfer[axle]).abs() < 0.03 * transfer[axle]);
    }
}

#[test]
fn steady_circle_understeer_gradient_matches_the_loaded_axle_stiffnesses() {
    // Constant steer at rising speed (ISO 4138's constant steer-angle method).
    // The understeer gradient delta - L/R = K a_y is taken against the hand
    // value from the axle stiffnesses at the loaded state: each axle's outer and
    // inner tyre loads from the hand load transfer, since the tyres' stiffness is
    // degressive in load, transfer softens the axle that takes more of it.
    let v = light_bus();
    let plant = Plant::passive(v, IntegrationParams::default());
    let (front_n, rear_n) = static_loads_n(&v);
    let m = v.total_mass_kg();
    let (a, b, l) = (v.cg_to_front_axle_m, v.cg_to_rear_axle_m, v.wheelbase_m());
    let delta = 0.03;
    for kmh in [40.0, 50.0, 60.0] {
        let u = kmh / 3.6;
        let s = steady(&plant, u, delta, 0.0);
        let r = s.yaw_rate_radps;
        let ay = u * r;
        let k_sim = (delta - l * r / u) / ay;
        let (_, dfz) = loaded_state_by_hand(&v, ay);
        let cf = axle_stiffness(
            front_n + dfz[0],
            front_n - dfz[0],
            v.front.tyres_per_corner as f64,
        );
        let cr = axle_stiffness(
            rear_n + dfz[1],
            rear_n - dfz[1],
            v.rear.tyres_per_corner as f64,
        );
        let k_loaded = m / l * (b / cf - a / cr);
        let cf0 = axle_stiffness(front_n, front_n, v.front.tyres_per_corner as f64);
        let cr0 = axle_stiffness(rear_n, rear_n, v.rear.tyres_per_corner as f64);
        let k_static = m / l * (b / cf0 - a / cr0);
        eprintln!(
            "{kmh} km/h, a_y {ay:.2} m/s^2: K {:.5} rad/(m/s^2), hand at loaded state {:.5}, at static load {:.5}",
            k_sim, k_loaded, k_static
        );
        // Stated tolerance 3 %: the hand value takes the tyres as linear at their
        // loaded stiffness, and at 2 m/s^2 the Magic Formula has begun to bend.
        assert!(
            (k_sim - k_loaded).abs() < 0.03 * k_loaded,
            "{kmh} km/h: K {k_sim} vs {k_loaded}"
        );
        assert!(
            (k_sim - k_loaded).abs() < (k_sim - k_static).abs(),
            "{kmh} km/h: the load transfer must show"
        );
    }
}

#[test]
fn relaxation_length_builds_the_force_over_distance() {
    // A steer step from straight ahead. The force must follow the slip through a
    // first-order lag in distance rolled, d(a')/dx = (a - a') / sigma(Fz), not
    // the slip itself. The lag is integrated here exactly per 1 ms step (the
    // plant takes explicit 0.1 ms substeps) from the kinematic slip of the front
    // left wheel, and the plant's force must be the Magic Formula at that slip.
    let v = light_bus();
    let plant = Plant::passive(v, IntegrationParams::default());
    let fz0 = 4000.0 * 1.449275362;
    let sigma_m = |fz: f64| 1.9 * 0.379 * 1.449275362 * (2.0 * (fz / (2.25 * fz0)).atan()).sin();
    let delta = 0.01;
    for kmh in [20.0, 60.0] {
        let u = kmh / 3.6;
        let sc = scenario(
            &v,
            Surface::Flat,
            u,
            Manoeuvre::StepSteer {
                amplitude_rad: delta,
                start_s: 0.0,
                ramp_s: 0.0,
            },
        );
        let mut s = plant.static_equilibrium(0.0);
        let (x, y) = (v.cg_to_front_axle_m, 0.5 * v.front.track_m);
        let mut lagged = 0.0;
        let mut worst: f64 = 0.0;
        let mut first_share = 0.0;
        for k in 0..1000 {
            let slip_before = delta
                - ((s.lateral_velocity_mps + x * s.yaw_rate_radps) / (u - y * s.yaw_rate_radps))
                    .atan();
            let input = sc.input(s.time_s, 1e-3, &s, [0.0; 4]);
            plant.step(&mut s, &input);
            let slip_after = delta
                - ((s.lateral_velocity_mps + x * s.yaw_rate_radps) / (u - y * s.yaw_rate_radps))
                    .atan();
            let decay = (-(u - y * s.yaw_rate_radps) * 1e-3 / sigma_m(s.out.tyre_force_n[0])).exp();
            lagged = 0.5 * (slip_before + slip_after)
                + (lagged - 0.5 * (slip_before + slip_after)) * decay;
            let expected = v.tyre.lateral_force_n(lagged, s.out.tyre_force_n[0]);
            worst = worst.max((s.out.lateral_force_n[0] - expected).abs());
            if k == 0 {
                first_share = s.out.lateral_force_n[0]
                    / v.tyre.lateral_force_n(slip_after, s.out.tyre_force_n[0]);
            }
        }
        let steady = s.out.lateral_force_n[0].abs();
        eprintln!(
            "{kmh} km/h: after 1 ms the force is {:.1} % of the slip's; largest gap to the lag in distance {:.1} N of {steady:.0} N",
            first_share * 100.0,
            worst
        );
        // One millisecond rolls u * 1 ms of a 0.87 m relaxation length.
        let rolled = 1.0 - (-u * 1e-3 / sigma_m(s.out.tyre_force_n[0])).exp();
        assert!(
            (first_share - rolled).abs() < 0.3 * rolled,
            "{kmh} km/h: {first_share} vs {rolled}"
        );
        assert!(worst < 0.01 * steady, "{kmh} km/h: gap {worst} N");
    }
}

#[test]
fn undamped_car_keeps_its_energy_bounded_through_a_weave() {
    // No dampers and no tyre damping: only the tyres' side slip takes energy
    // out. Through the weave the energy of the motion stays that of a 3 m/s^2
    // weave, and once the driver is straight again it can only fall.
    let v = light_bus();
    let plant = undamped(v);
    let flat = [0.0; 4];
    let u = 50.0 / 3.6;
    let weave = scenario(&v, Surface::Flat, u, Manoeuvre::paper_snaking());
    let mut s = plant.static_equilibrium(0.0);
    let e_static = plant.energy(&s, &flat).total_j();
    let mut peak: f64 = 0.0;
    // Past the last stake, then the wheel is let go straight.
    let weave_s = (45.0 - 15.0 + 6.0 * 30.0 + 15.0) / u;
    run(&plant, &weave, &mut s, weave_s, 0.0, |s, _| {
        peak = peak.max(plant.energy(s, &flat).total_j() - e_static)
    });
    let at_end = plant.energy(&s, &flat).total_j() - e_static;
    let mut after = Vec::new();
    let straight = scenario(&v, Surface::Flat, u, Manoeuvre::Straight);
    run(&plant, &straight, &mut s, 20.0, 0.0, |s, _| {
        after.push(plant.energy(s, &flat).total_j() - e_static)
    });
    let later_max = after.iter().copied().fold(f64::MIN, f64::max);
    let last = *after.last().unwrap();
    eprintln!("undamped weave: peak {peak:.1} J, at the end {at_end:.1} J, highest after {later_max:.1} J, last {last:.1} J");
    assert!(after.iter().all(|e| e.is_finite()));
    // The weave's lateral and yaw kinetic energy at 3 m/s^2 is a few kJ.
    assert!(peak < 20_000.0, "peak {peak} J");
    assert!(
        later_max < 1.01 * at_end + 1.0,
        "energy grew after the weave: {later_max} J from {at_end} J"
    );
}

/// Yaw-rate overshoot (fraction) and response time (s, from 50 % steer to 90 %
/// of the steady yaw rate) of an ISO 7401 step steer.
fn step_steer_figures(plant: &Plant, current_a: f64) -> (f64, f64) {
    let v = plant.vehicle;
    let (start_s, ramp_s) = (1.0, 0.1);
    let man = Manoeuvre::StepSteer {
        amplitude_rad: 0.035,
        start_s,
        ramp_s,
    };
    let sc = scenario(&v, Surface::Flat, 80.0 / 3.6, man);
    let mut s = plant.static_equilibrium(current_a);
    let mut trace = Vec::new();
    run(plant, &sc, &mut s, 6.0, current_a, |s, _| {
        trace.push((s.time_s, s.yaw_rate_radps))
    });
    let steady = trace.last().unwrap().1;
    let peak = trace.iter().map(|t| t.1).fold(0.0, f64::max);
    let t90 = trace.iter().find(|t| t.1 >= 0.9 * steady).unwrap().0;
    ((peak - steady) / steady, t90 - (start_s + 0.5 * ramp_s))
}

#[test]
fn step_steer_response_depends_on_the_damper_current() {
    let v = light_bus();
    let plant = |substeps| {
        Plant::new(
            v,
            [Damper::Mr(table1()); 4],
            IntegrationParams {
                step_s: 1e-3,
                substeps,
            },
        )
    };
    let (o0, t0) = step_steer_figures(&plant(10), 0.0);
    let (o2, t2) = step_steer_figures(&plant(10), 2.0);
    eprintln!("step steer 80 km/h: 0 A overshoot {:.2} % response {:.3} s; 2 A overshoot {:.2} % response {:.3} s", o0 * 100.0, t0, o2 * 100.0, t2);
    assert!(
        (o0 - o2).abs() > 0.002 || (t0 - t2).abs() > 0.002,
        "the dampers should change the response"
    );
}

#[test]
fn a_lifted_wheel_has_no_grip() {
    // Cornering at 60 km/h, then the front left wheel is lifted clear of the
    // road for one step: its vertical and its lateral force are both zero, and
    // the others still carry the car.
    let v = light_bus();
    let plant = Plant::passive(v, IntegrationParams::default());
    let mut s = steady(&plant, 60.0 / 3.6, 0.02, 0.0);
    assert!(s.out.lateral_force_n[0].abs() > 100.0);
    s.wheel_m[0] += 0.05;
    let sc = scenario(
        &v,
        Surface::Flat,
        60.0 / 3.6,
        Manoeuvre::StepSteer {
            amplitude_rad: 0.02,
            start_s: 0.0,
            ramp_s: 0.0,
        },
    );
    let input = sc.input(s.time_s, 1e-3, &s, [0.0; 4]);
    plant.step(&mut s, &input);
    assert_eq!(s.out.tyre_force_n[0], 0.0);
    assert_eq!(s.out.lateral_force_n[0], 0.0);
    assert!(
        s.out.lateral_force_n[1..].iter().all(|f| f.abs() > 100.0),
        "{:?}",
        s.out.lateral_force_n
    );
}

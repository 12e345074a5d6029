//! The full-car plant against references it does not compute: a 10x finer step,
//! energy conservation and balance, hand-computed static deflections, and a
//! snaking driver that follows its stakes (handling against closed forms: `handling`).

use skyloop_plant::damper::{Damper, PassiveDamper};
use skyloop_plant::manoeuvre::{Manoeuvre, Scenario};
use skyloop_plant::road::{Profile, Road, RoadClass, Surface};
use skyloop_plant::vehicle::{Input, IntegrationParams, Plant, State};
use skyloop_plant::vehicle_params::VehicleParams;
use skyloop_tests::{light_bus, rms, table1};

const G: f64 = 9.80665;

pub(crate) fn scenario(
    v: &VehicleParams,
    surface: Surface,
    speed_mps: f64,
    manoeuvre: Manoeuvre,
) -> Scenario {
    Scenario {
        road: Road {
            surface,
            wheelbase_m: v.wheelbase_m(),
        },
        speed_mps,
        manoeuvre,
    }
}

fn random_road(
    v: &VehicleParams,
    class: RoadClass,
    seed: u64,
    speed_mps: f64,
    seconds: f64,
) -> Surface {
    Surface::Random(Profile::iso8608(
        class,
        seed,
        -v.wheelbase_m(),
        speed_mps * seconds + 10.0,
        v.front.track_m,
        1.0,
    ))
}

/// Steps `seconds` at 1 ms and calls `each` after every step.
pub(crate) fn run(
    plant: &Plant,
    sc: &Scenario,
    s: &mut State,
    seconds: f64,
    current_a: f64,
    mut each: impl FnMut(&State, &Input),
) {
    let dt = plant.integration().step_s;
    let steps = (seconds / dt).round() as usize;
    for _ in 0..steps {
        let input = sc.input(s.time_s, dt, s, [current_a; 4]);
        plant.step(s, &input);
        each(s, &input);
    }
}

fn mr_plant(v: VehicleParams, substeps: u32) -> Plant {
    Plant::new(
        v,
        [Damper::Mr(table1()); 4],
        IntegrationParams {
            step_s: 1e-3,
            substeps,
        },
    )
}

#[test]
fn one_ms_step_matches_a_10x_finer_step() {
    // Grade C at 80 km/h for 5 s: the 10-substep step (100 us) against 100 substeps (10 us).
    let v = light_bus();
    let speed = 80.0 / 3.6;
    let sc = scenario(
        &v,
        random_road(&v, RoadClass::C, 11, speed, 5.0),
        speed,
        Manoeuvre::Straight,
    );
    for make in [
        |v: VehicleParams, n: u32| {
            Plant::passive(
                v,
                IntegrationParams {
                    step_s: 1e-3,
                    substeps: n,
                },
            )
        },
        |v: VehicleParams, n: u32| mr_plant(v, n),
    ] {
        let mut series = Vec::new();
        for substeps in [10, 100] {
            let plant = make(v, substeps);
            let mut s = plant.static_equilibrium(1.0);
            let mut accel = Vec::new();
            let mut defl = Vec::new();
            run(&plant, &sc, &mut s, 5.0, 1.0, |s, _| {
                accel.push(s.out.heave_accel_mps2);
                defl.push(s.out.deflection_m[0]);
            });
            series.push((accel, defl));
        }
        let (a, b) = (&series[0], &series[1]);
        let diff = |x: &[f64], y: &[f64]| {
            rms(&x.iter().zip(y).map(|(p, q)| p - q).collect::<Vec<_>>()) / rms(y)
        };
        let accel_err = diff(&a.0, &b.0);
        let defl_err = diff(&a.1, &b.1);
        eprintln!(
            "1 ms vs 0.1 ms: heave acceleration rms error {:.3} %, deflection {:.3} %",
            accel_err * 100.0,
            defl_err * 100.0
        );
        // Stated tolerance: 3 % of the signal's rms for acceleration, 1 % for deflection.
        assert!(accel_err < 0.03, "acceleration error {accel_err}");
        assert!(defl_err < 0.01, "deflection error {defl_err}");
    }
}

/// The light bus with no dampers and no tyre damping: a conservative system.
pub(crate) fn undamped(mut v: VehicleParams) -> Plant {
    v.front.tyre_damping_ns_per_m = 0.0;
    v.rear.tyre_damping_ns_per_m = 0.0;
    Plant::new(
        v,
        [Damper::Passive(PassiveDamper::linear(0.0)); 4],
        IntegrationParams::default(),
    )
}

fn perturbed(plant: &Plant, heave_m: f64) -> State {
    let mut s = plant.static_equilibrium(0.0);
    s.heave_m += heave_m;
    s.pitch_rad += 0.01;
    s.roll_rad += 0.02;
    s.wheel_m[0] += 0.01;
    s.wheel_rate_mps[3] = -0.3;
    s.roll_rate_radps = 0.1;
    s
}

#[test]
fn undamped_car_conserves_energy() {
    let v = light_bus();
    let plant = undamped(v);
    let sc = scenario(&v, Surface::Flat, 0.0, Manoeuvre::Straight);
    let flat = [0.0; 4];
    let equilibrium = plant
        .energy(&plant.static_equilibrium(0.0), &flat)
        .total_j();
    // Small motion, then a 0.15 m drop that hits the rebound stops and lifts the tyres.
    for heave_m in [0.02, 0.15] {
        let mut s = perturbed(&plant, heave_m);
        let e0 = plant.energy(&s, &flat).total_j();
        let mut worst: f64 = 0.0;
        let mut lifted = false;
        run(&plant, &sc, &mut s, 10.0, 0.0, |s, _| {
            worst = worst.max((plant.energy(s, &flat).total_j() - e0).abs());
            lifted |= s.out.tyre_force_n.contains(&0.0);
        });
        let motion_j = e0 - equilibrium;
        eprintln!("undamped, {heave_m} m: energy drift {:.4} % of {motion_j:.1} J (a tyre lifted: {lifted})", worst / motion_j * 100.0);
        // Stated tolerance: 0.5 % of the energy of the motion over 10 s.
        assert!(worst < 0.005 * motion_j, "drift {worst} J of {motion_j} J");
        if heave_m > 0.1 {
            assert!(lifted, "the large drop should lift a tyre");
        }
    }
}

#[test]
fn energy_lost_equals_damper_work() {
    let mut v = light_bus();
    v.front.tyre_damping_ns_per_m = 0.0;
    v.rear.tyre_damping_ns_per_m = 0.0;
    let sc = scenario(&v, Surface::Flat, 0.0, Manoeuvre::Straight);
    let flat = [0.0; 4];
    for plant in [
        Plant::passive(v, IntegrationParams::default()),
        mr_plant(v, 10),
    ] {
        let mut s = perturbed(&plant, 0.05);
        let e0 = plant.energy(&s, &flat).total_j();
        // Damper work from the 1 ms samples by the trapezoidal rule, outside the plant.
        let mut work_j = 0.0;
        let mut last_power = None::<f64>;
        run(&plant, &sc, &mut s, 6.0, 1.0, |s, _| {
            let p: f64 = (0..4)
                .map(|i| s.out.damper_force_n[i] * s.out.deflection_rate_mps[i])
                .sum();
            if let Some(lp) = last_power {
                work_j += 0.5 * (lp + p) * 1e-3;
            }
            last_power = Some(p);
        });
        let lost_j = e0 - plant.energy(&s, &flat).total_j();
        eprintln!("energy lost {lost_j:.2} J, damper work {work_j:.2} J");
        assert!(lost_j > 100.0);
        // Stated tolerance: 2 % (the work integral starts one sample late and is sampled at 1 ms).
        assert!(
            (lost_j - work_j).abs() < 0.02 * lost_j,
            "lost {lost_j} J, damper work {work_j} J"
        );
    }
}

#[test]
fn settles_to_hand_computed_static_deflections() {
    // Hand calculation from the parameter file: the lever rule splits the body's
    // weight between the axles, half to each side; each spring carries its corner's
    // sprung load, each tyre that plus its wheel.
    let v = light_bus();
    let (a, b) = (v.cg_to_front_axle_m, v.cg_to_rear_axle_m);
    let sprung = [
        v.sprung_mass_kg * G * b / (a + b) / 2.0,
        v.sprung_mass_kg * G * b / (a + b) / 2.0,
        v.sprung_mass_kg * G * a / (a + b) / 2.0,
        v.sprung_mass_kg * G * a / (a + b) / 2.0,
    ];
    let axles = [v.front, v.front, v.rear, v.rear];
    let plant = Plant::passive(v, IntegrationParams::default());
    // From the unloaded state: springs and tyres at free length, released under gravity.
    let mut s = State::default();
    let sc = scenario(&v, Surface::Flat, 0.0, Manoeuvre::Straight);
    run(&plant, &sc, &mut s, 30.0, 0.0, |_, _| {});
    for i in 0..4 {
        let spring_m = sprung[i] / axles[i].spring_rate_n_per_m;
        let tyre_m = (sprung[i] + axles[i].unsprung_mass_kg * G) / axles[i].tyre_stiffness_n_per_m;
        let x = if i < 2 { a } else { -b };
        let y = if i % 2 == 0 {
            axles[i].track_m / 2.0
        } else {
            -axles[i].track_m / 2.0
        };
        let body_corner = s.heave_m + y * s.roll_rad.sin() - x * s.pitch_rad.sin();
        let spring_sim = s.wheel_m[i] - body_corner;
        let tyre_sim = -s.wheel_m[i];
        eprintln!("corner {i}: spring {spring_sim:.6} m (hand {spring_m:.6}), tyre {tyre_sim:.6} m (hand {tyre_m:.6})");
        assert!(
            (spring_sim - spring_m).abs() < 1e-5,
            "corner {i}: spring {spring_sim} vs {spring_m}"
        );
        assert!(
            (tyre_sim - tyre_m).abs() < 1e-6,
            "corner {i}: tyre {tyre_sim} vs {tyre_m}"
        );
        assert!(s.out.deflection_m[i].abs() < 1e-5);
    }
    // And the plant's own equilibrium is one: nothing moves from it.
    let mut eq = plant.static_equilibrium(0.0);
    let input = sc.input(0.0, 1e-3, &eq, [0.0; 4]);
    plant.step(&mut eq, &input);
    assert!(
        eq.out.heave_accel_mps2.abs() < 1e-9 && eq.out.pitch_accel_radps2.abs() < 1e-9,
        "{:?}",
        eq.out
    );
}

#[test]
fn snaking_at_50_kmh_follows_the_stakes() {
    let v = light_bus();
    let plant = Plant::passive(v, IntegrationParams::default());
    let man = Manoeuvre::paper_snaking();
    let sc = scenario(&v, Surface::Flat, 50.0 / 3.6, man);
    let mut s = plant.static_equilibrium(0.0);
    let mut worst_m: f64 = 0.0;
    let mut peak_ay: f64 = 0.0;
    run(&plant, &sc, &mut s, 20.0, 0.0, |s, _| {
        worst_m = worst_m.max((s.position_y_m - man.path_y_m(s.position_x_m)).abs());
        peak_ay = peak_ay.max(s.out.lateral_accel_mps2.abs());
    });
    eprintln!(
        "snaking: worst path error {worst_m:.3} m, peak lateral acceleration {peak_ay:.2} m/s^2"
    );
    // The driver keeps within half a metre of the path, and the weave is a real one.
    assert!(worst_m < 0.5);
    assert!(peak_ay > 2.0 && peak_ay < 6.0);
}

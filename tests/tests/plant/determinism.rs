//! The step is deterministic: the same inputs and seed give bit-identical states.

use skyloop_plant::damper::Damper;
use skyloop_plant::manoeuvre::{Manoeuvre, Scenario};
use skyloop_plant::road::{Profile, Road, RoadClass, Surface};
use skyloop_plant::sensors::{SensorParams, Sensors};
use skyloop_plant::vehicle::{IntegrationParams, Plant, State};
use skyloop_tests::{light_bus, param_path, table1};

fn run_once() -> (State, Vec<u64>) {
    let v = light_bus();
    let plant = Plant::new(v, [Damper::Mr(table1()); 4], IntegrationParams::default());
    let profile = Profile::iso8608(
        RoadClass::D,
        99,
        -v.wheelbase_m(),
        200.0,
        v.front.track_m,
        1.0,
    );
    let sc = Scenario {
        road: Road {
            surface: Surface::Random(profile),
            wheelbase_m: v.wheelbase_m(),
        },
        speed_mps: 15.0,
        manoeuvre: Manoeuvre::paper_snaking(),
    };
    let mut sensors = Sensors::new(
        SensorParams::load(&param_path("sensors_bench.toml")).unwrap(),
        &v,
        5,
    );
    let mut s = plant.static_equilibrium(0.5);
    let mut trace = Vec::new();
    for k in 0..3000 {
        let i = 1.0 + (k as f64 * 0.01).sin();
        let input = sc.input(s.time_s, 1e-3, &s, [i, 2.0 - i, 0.3, 1.7]);
        plant.step(&mut s, &input);
        let frame = sensors.sample(&s, input.steer_angle_rad, input.speed_mps);
        trace.extend(frame.values.iter().map(|v| v.to_bits()));
    }
    (s, trace)
}

#[test]
fn same_inputs_same_bits() {
    let (a, ta) = run_once();
    let (b, tb) = run_once();
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    assert!(a == b);
    assert!(ta == tb);
}

//! The plant's per-cycle work allocates nothing: the nodes' counting global
//! allocator (`skyloop_runtime::alloc_count`) watches the stepping thread after setup.

use skyloop_plant::damper::Damper;
use skyloop_plant::manoeuvre::{Manoeuvre, Scenario};
use skyloop_plant::road::{Profile, Road, RoadClass, Surface};
use skyloop_plant::sensors::{SensorParams, Sensors};
use skyloop_plant::vehicle::{IntegrationParams, Plant};
use skyloop_runtime::alloc_count::{unwatch, watch, CountingAlloc};
use skyloop_tests::{light_bus, param_path, table1};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[test]
fn stepping_plant_road_and_sensors_allocates_nothing() {
    let v = light_bus();
    let plant = Plant::new(v, [Damper::Mr(table1()); 4], IntegrationParams::default());
    let profile = Profile::iso8608(
        RoadClass::C,
        1,
        -v.wheelbase_m(),
        300.0,
        v.front.track_m,
        1.0,
    );
    let sc = Scenario {
        road: Road {
            surface: Surface::Random(profile),
            wheelbase_m: v.wheelbase_m(),
        },
        speed_mps: 22.0,
        manoeuvre: Manoeuvre::paper_snaking(),
    };
    let mut sensors = Sensors::new(
        SensorParams::load(&param_path("sensors_bench.toml")).unwrap(),
        &v,
        3,
    );
    let mut s = plant.static_equilibrium(1.0);

    // The check itself must be able to fail.
    watch();
    let probe = vec![1u8; 16];
    assert!(unwatch().0 >= 1, "the counting allocator sees allocations");
    drop(probe);

    watch();
    for _ in 0..5000 {
        let input = sc.input(s.time_s, 1e-3, &s, [1.0; 4]);
        plant.step(&mut s, &input);
        std::hint::black_box(sensors.sample(&s, input.steer_angle_rad, input.speed_mps));
    }
    assert_eq!(unwatch().0, 0, "allocations in the loop");
}

#[test]
fn controller_step_allocates_nothing() {
    use skyloop_controller::estimator::EstimatorParams;
    use skyloop_controller::failsafe::{ControllerInput, FailsafeParams};
    use skyloop_controller::nnpid::NnPidParams;
    use skyloop_controller::skyhook::{Skyhook, SkyhookLaw};
    use skyloop_controller::{Controller, ControllerParams, Law};

    let v = light_bus();
    let plant = Plant::new(v, [Damper::Mr(table1()); 4], IntegrationParams::default());
    let profile = Profile::iso8608(
        RoadClass::C,
        2,
        -v.wheelbase_m(),
        300.0,
        v.front.track_m,
        1.0,
    );
    let sc = Scenario {
        road: Road {
            surface: Surface::Random(profile),
            wheelbase_m: v.wheelbase_m(),
        },
        speed_mps: 22.0,
        manoeuvre: Manoeuvre::paper_snaking(),
    };
    let mut sensors = Sensors::new(
        SensorParams::load(&param_path("sensors_bench.toml")).unwrap(),
        &v,
        3,
    );
    let p = ControllerParams {
        law: Law::NnPid,
        dt_s: 1e-3,
        skyhook: Skyhook {
            law: SkyhookLaw::Hybrid { alpha: 0.7 },
            c_sky_ns_per_m: 6000.0,
            c_ground_ns_per_m: 2000.0,
        },
        nnpid: NnPidParams::default(),
        failsafe: FailsafeParams::default(),
        estimator: EstimatorParams::default(),
        lag_compensation: true,
    };
    let mut c = Controller::new(p, &skyloop_tests::ecu_calibration(), None);
    let mut s = plant.static_equilibrium(0.3);
    let mut cmd = [0.3; 4];
    watch();
    for k in 0..5000u32 {
        let input = sc.input(s.time_s, 1e-3, &s, cmd);
        plant.step(&mut s, &input);
        let frame = sensors.sample(&s, input.steer_angle_rad, input.speed_mps);
        cmd = c
            .step(&ControllerInput {
                frame,
                alive_counter: k as u8,
                fresh: k % 97 != 0,
                link_ok: true,
            })
            .current_cmd_a;
    }
    assert_eq!(unwatch().0, 0, "allocations in the controller step");
}

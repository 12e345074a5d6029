//! The step is deterministic: the same inputs and seed give bit-identical
//! states, here and on any machine of the same target and libm.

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

/// FNV-1a over 64-bit words: a digest with no dependency that could change it.
fn digest(words: impl IntoIterator<Item = u64>) -> u64 {
    words.into_iter().fold(0xcbf2_9ce4_8422_2325, |h, w| {
        w.to_le_bytes()
            .iter()
            .fold(h, |h, b| (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3))
    })
}

/// The same inputs give the same bits in any process on any machine: the
/// digest of three seconds of states and sensor frames is a constant. It holds
/// for x86_64-unknown-linux-gnu builds of this Cargo.lock on glibc's libm
/// (Debian 12), as the golden digests of `skyloop run` do; a change to the
/// physics, the road or the sensors changes it on purpose.
#[test]
fn same_inputs_same_bits_on_any_machine() {
    let (s, trace) = run_once();
    let state = format!("{s:?}");
    let d = digest(trace.iter().copied().chain(state.bytes().map(u64::from)));
    assert_eq!(d, GOLDEN, "digest {d:#018x}: the plant's steps changed");
}

const GOLDEN: u64 = 0xf5f9_ee5c_eaf2_026f;

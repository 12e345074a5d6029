//! Sensors: ideal ones read the truth, accelerometers agree with the numerical
//! derivative of the body's corner velocity, noise has its stated statistics, and
//! each fault mode does what it says, then lets go.

use skyloop_plant::manoeuvre::{Manoeuvre, Scenario};
use skyloop_plant::road::{Road, Surface, Tracks};
use skyloop_plant::sensors::{
    Channel, ChannelSpec, FaultMode, SensorFault, SensorParams, Sensors, CHANNELS,
};
use skyloop_plant::vehicle::{IntegrationParams, Plant};
use skyloop_tests::{light_bus, param_path};

#[test]
fn shipped_sensor_file_loads() {
    let p = SensorParams::load(&param_path("sensors_bench.toml")).unwrap();
    assert_eq!(p.channels[Channel::AccelFl as usize].noise_std, 0.02);
}

#[test]
fn accelerometers_agree_with_the_derivative_of_corner_velocity() {
    let v = light_bus();
    let plant = Plant::passive(v, IntegrationParams::default());
    let sc = Scenario {
        road: Road {
            surface: Surface::Bump {
                at_m: 5.0,
                length_m: 2.0,
                height_m: 0.03,
                tracks: Tracks::Left,
            },
            wheelbase_m: v.wheelbase_m(),
        },
        speed_mps: 10.0,
        manoeuvre: Manoeuvre::Straight,
    };
    let sensors = Sensors::new(SensorParams::default(), &v, 1);
    let mut s = plant.static_equilibrium(0.0);
    let corner_rate = |s: &skyloop_plant::vehicle::State, i: usize| {
        let (x, y) = (v.corner_x_m(i), v.corner_y_m(i));
        s.heave_rate_mps + y * s.roll_rate_radps * s.roll_rad.cos()
            - x * s.pitch_rate_radps * s.pitch_rad.cos()
    };
    let mut worst: f64 = 0.0;
    let mut peak: f64 = 0.0;
    for _ in 0..2000 {
        let before = s;
        let input = sc.input(s.time_s, 1e-3, &s, [0.0; 4]);
        plant.step(&mut s, &input);
        let truth = sensors.truth(&s, 0.0, 10.0);
        for i in 0..4 {
            let numeric = (corner_rate(&s, i) - corner_rate(&before, i)) / 1e-3;
            worst = worst.max((numeric - truth[i]).abs());
            peak = peak.max(truth[i].abs());
        }
    }
    eprintln!(
        "accelerometers: worst difference {worst:.4} m/s^2 against a peak of {peak:.3} m/s^2"
    );
    assert!(peak > 1.0);
    assert!(worst < 0.05 * peak, "{worst} vs peak {peak}");
}

fn frames(params: SensorParams, n: usize) -> Vec<skyloop_plant::sensors::SensorFrame> {
    let v = light_bus();
    let plant = Plant::passive(v, IntegrationParams::default());
    let mut s = plant.static_equilibrium(0.0);
    s.roll_rate_radps = 0.05;
    let mut sensors = Sensors::new(params, &v, 9);
    (0..n)
        .map(|k| {
            s.time_s = k as f64 * 1e-3;
            s.roll_rate_radps = 0.05 + 1e-4 * k as f64;
            sensors.sample(&s, 0.01, 20.0)
        })
        .collect()
}

#[test]
fn noise_bias_and_quantisation_have_their_stated_values() {
    let mut p = SensorParams::default();
    let spec = ChannelSpec {
        noise_std: 0.05,
        bias: 0.3,
        lsb: 0.01,
    };
    p.channels[Channel::Speed as usize] = spec;
    let f = frames(p, 20000);
    let x: Vec<f64> = f.iter().map(|f| f.get(Channel::Speed)).collect();
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let std = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt();
    eprintln!("speed channel: mean {mean:.4} (20.3), std {std:.4} (0.05 with 0.01 LSB)");
    assert!((mean - 20.3).abs() < 3.0 * 0.05 / (x.len() as f64).sqrt() + 1e-3);
    // Quantisation adds lsb^2 / 12 to the variance.
    let expected = (0.05f64.powi(2) + 0.01f64.powi(2) / 12.0).sqrt();
    assert!((std / expected - 1.0).abs() < 0.03, "{std} vs {expected}");
    for v in &x {
        assert!(
            ((v / 0.01).round() * 0.01 - v).abs() < 1e-9,
            "{v} is not on the 0.01 grid"
        );
    }
    // Ideal channels read the truth.
    assert!(f
        .iter()
        .all(|f| f.get(Channel::SteerAngle) == 0.01 && f.valid == (1 << CHANNELS) - 1));
}

#[test]
fn faults_act_in_their_window_and_release() {
    let mut p = SensorParams::default();
    let window = |channel, mode| SensorFault {
        channel,
        mode,
        start_s: 0.1,
        end_s: 0.2,
    };
    assert!(p.add_fault(window(Channel::RollRate, FaultMode::Stuck)));
    assert!(p.add_fault(window(Channel::Speed, FaultMode::Dropout)));
    assert!(p.add_fault(window(Channel::SteerAngle, FaultMode::Nan)));
    let f = frames(p, 300);
    let before = f[99].get(Channel::RollRate);
    for fr in &f[100..200] {
        assert_eq!(
            fr.get(Channel::RollRate),
            before,
            "stuck holds the last good value"
        );
        assert!(!fr.is_valid(Channel::Speed) && fr.get(Channel::Speed) == 0.0);
        assert!(fr.get(Channel::SteerAngle).is_nan() && fr.is_valid(Channel::SteerAngle));
        assert!(fr.is_valid(Channel::RollRate) && fr.is_valid(Channel::AccelFl));
    }
    for (k, fr) in f.iter().enumerate().skip(200) {
        assert_eq!(
            fr.get(Channel::RollRate),
            0.05 + 1e-4 * k as f64,
            "released"
        );
        assert!(fr.is_valid(Channel::Speed) && fr.get(Channel::SteerAngle) == 0.01);
    }
}

#[test]
fn bad_fault_entries_are_named() {
    let dir = std::env::temp_dir().join(format!("skyloop-sensors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("s.toml");
    std::fs::write(
        &file,
        "[[fault]]\nchannel = \"roll_rate_radps\"\nmode = \"melted\"\nstart_s = 1.0\nend_s = 2.0\n",
    )
    .unwrap();
    let e = SensorParams::load(&file).unwrap_err().to_string();
    assert!(e.ends_with("s.toml:3: key `fault[0].mode`: unknown variant `melted`, expected one of `stuck`, `dropout`, `nan`"), "{e}");
    std::fs::write(&file, "[channel.roll_rate]\nnoise_std = 0.1\n").unwrap();
    let e = SensorParams::load(&file).unwrap_err().to_string();
    assert!(
        e.contains(":1: key `channel.roll_rate`: unknown channel"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

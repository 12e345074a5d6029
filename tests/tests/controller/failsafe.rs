//! The fail-safe engages on NaN, dropout, out-of-range values, a frozen alive
//! counter and a timeout, commands the passive current meanwhile, and releases.

use skyloop_controller::estimator::EstimatorParams;
use skyloop_controller::failsafe::{ControllerInput, FailsafeParams, Fault};
use skyloop_controller::nnpid::NnPidParams;
use skyloop_controller::skyhook::{Skyhook, SkyhookLaw};
use skyloop_controller::{Controller, ControllerParams, Law};
use skyloop_plant::sensors::{Channel, SensorFrame, CHANNELS};

fn controller() -> Controller {
    let p = ControllerParams {
        law: Law::NnPid,
        dt_s: 1e-3,
        skyhook: Skyhook {
            law: SkyhookLaw::Continuous,
            c_sky_ns_per_m: 6000.0,
            c_ground_ns_per_m: 0.0,
        },
        nnpid: NnPidParams::default(),
        failsafe: FailsafeParams {
            passive_current_a: 0.3,
            timeout_cycles: 5,
            frozen_cycles: 3,
            recover_cycles: 20,
        },
        estimator: EstimatorParams::default(),
        lag_compensation: false,
    };
    Controller::new(p, &skyloop_tests::ecu_calibration(), None)
}

fn good(k: u32) -> ControllerInput {
    let mut values = [0.0; CHANNELS];
    values[Channel::AccelFl as usize] = 0.3 * (k as f64 * 0.05).sin();
    values[Channel::RollRate as usize] = 0.02 * (k as f64 * 0.01).cos();
    values[Channel::Speed as usize] = 20.0;
    ControllerInput {
        frame: SensorFrame {
            time_s: k as f64 * 1e-3,
            values,
            valid: (1 << CHANNELS) - 1,
        },
        alive_counter: k as u8,
        fresh: true,
        link_ok: true,
    }
}

/// Runs `bad` for cycles 100..150 and returns the fault seen, the first cycle
/// engaged and the first cycle released.
fn run(bad: impl Fn(u32, ControllerInput) -> ControllerInput) -> (Fault, u32, u32) {
    let mut c = controller();
    let (mut fault, mut on, mut off) = (None, None, None);
    for k in 0..300u32 {
        let input = if (100..150).contains(&k) {
            bad(k, good(k))
        } else {
            good(k)
        };
        let cmd = c.step(&input);
        match (cmd.failsafe, on, off) {
            (Some(f), None, _) => {
                fault = Some(f);
                on = Some(k);
                assert_eq!(cmd.current_cmd_a, [0.3; 4], "passive current while engaged");
            }
            (None, Some(_), None) => off = Some(k),
            (Some(_), Some(_), _) => assert_eq!(cmd.current_cmd_a, [0.3; 4]),
            _ => {}
        }
        if k < 100 {
            assert!(cmd.failsafe.is_none(), "cycle {k}: {:?}", cmd.failsafe);
        }
    }
    (fault.expect("engaged"), on.unwrap(), off.expect("released"))
}

#[test]
fn nan_engages_at_once_and_releases_after_recover_cycles() {
    let (f, on, off) = run(|_, mut i| {
        i.frame.values[Channel::RollRate as usize] = f64::NAN;
        i
    });
    assert_eq!(f, Fault::NotFinite(Channel::RollRate));
    assert_eq!(
        (on, off),
        (100, 169),
        "engaged at the first bad frame, released after 20 good ones"
    );
}

#[test]
fn dropout_and_out_of_range_engage() {
    let (f, ..) = run(|_, mut i| {
        i.frame.valid &= !(1 << Channel::DeflectionRl as usize);
        i
    });
    assert_eq!(f, Fault::Dropout(Channel::DeflectionRl));
    let (f, ..) = run(|_, mut i| {
        i.frame.values[Channel::AccelFr as usize] = 400.0;
        i
    });
    assert_eq!(f, Fault::OutOfRange(Channel::AccelFr));
}

#[test]
fn frozen_alive_counter_engages_after_frozen_cycles() {
    let (f, on, off) = run(|_, mut i| {
        i.alive_counter = 99;
        i
    });
    assert_eq!(f, Fault::FrozenAliveCounter);
    // Cycle 100 carries 99 after 99 at cycle 99: frozen 1, 2, 3 at cycles 100, 101, 102.
    assert_eq!(on, 102);
    assert_eq!(off, 169);
}

#[test]
fn timeout_engages_after_timeout_cycles() {
    let (f, on, off) = run(|_, mut i| {
        i.fresh = false;
        i
    });
    assert_eq!(f, Fault::Timeout);
    assert_eq!(on, 104, "five cycles without a fresh frame");
    assert_eq!(off, 169);
}

/// A law of its own: the frame's speed as every corner's current, counting
/// what the controller tells it.
#[derive(Default)]
struct Echoing {
    held: u32,
    restarts: u32,
}

impl skyloop_controller::ControlLaw for Echoing {
    fn command(&mut self, frame: &SensorFrame) -> skyloop_controller::Command {
        skyloop_controller::Command {
            current_cmd_a: [frame.values[Channel::Speed as usize] / 10.0; 4],
            ..Default::default()
        }
    }
    fn held(&mut self, current_a: f64) {
        assert_eq!(current_a, 0.3);
        self.held += 1;
    }
    fn restart(&mut self) {
        self.restarts += 1;
    }
}

#[test]
fn any_law_runs_under_the_controllers_failsafe() {
    let failsafe = FailsafeParams {
        passive_current_a: 0.3,
        timeout_cycles: 5,
        frozen_cycles: 3,
        recover_cycles: 20,
    };
    let mut c = Controller::with_law(failsafe, Echoing::default());
    for k in 0..300u32 {
        let mut input = good(k);
        if (100..150).contains(&k) {
            input.frame.values[Channel::RollRate as usize] = f64::NAN;
        }
        let cmd = c.step(&input);
        // The passive current while the fail-safe holds (cycles 100 to 168: released after 20 good frames), the law's command else.
        let expected = if (100..169).contains(&k) { 0.3 } else { 2.0 };
        assert_eq!(cmd.current_cmd_a, [expected; 4], "cycle {k}");
    }
    assert_eq!((c.law().held, c.law().restarts), (69, 1));
}

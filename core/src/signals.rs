//! The plant's signals by name: what a plant FMU may give, what an exported
//! car gives, and what a device under test's bus can carry. The first
//! fourteen are the sensor channels ([`crate::channel::Channel::ALL`]), in
//! frame order; then the ride and state signals.

/// Every signal of the plant's interface: name, unit (as a model description
/// writes it) and meaning. The first fourteen are the sensor channels, in
/// frame order; then the ride and state signals.
pub const SIGNALS: [(&str, &str, &str); 37] = [
    (
        "accel_fl_mps2",
        "m/s2",
        "Body vertical acceleration above the front-left wheel",
    ),
    (
        "accel_fr_mps2",
        "m/s2",
        "Body vertical acceleration above the front-right wheel",
    ),
    (
        "accel_rl_mps2",
        "m/s2",
        "Body vertical acceleration above the rear-left wheel",
    ),
    (
        "accel_rr_mps2",
        "m/s2",
        "Body vertical acceleration above the rear-right wheel",
    ),
    ("roll_rate_radps", "rad/s", "Roll rate"),
    ("pitch_rate_radps", "rad/s", "Pitch rate"),
    ("yaw_rate_radps", "rad/s", "Yaw rate"),
    (
        "deflection_fl_m",
        "m",
        "Suspension deflection front-left, compression positive",
    ),
    ("deflection_fr_m", "m", "Suspension deflection front-right"),
    ("deflection_rl_m", "m", "Suspension deflection rear-left"),
    ("deflection_rr_m", "m", "Suspension deflection rear-right"),
    (
        "lateral_accel_mps2",
        "m/s2",
        "Lateral acceleration of the CG",
    ),
    ("speed_mps", "m/s", "Vehicle speed"),
    ("steer_angle_rad", "rad", "Road-wheel steering angle"),
    ("heave_m", "m", "Body heave at the CG, from static"),
    ("heave_rate_mps", "m/s", "Body heave rate"),
    (
        "heave_accel_mps2",
        "m/s2",
        "Body heave acceleration at the CG",
    ),
    ("pitch_rad", "rad", "Pitch angle, nose down positive"),
    ("pitch_accel_radps2", "rad/s2", "Pitch acceleration"),
    ("roll_rad", "rad", "Roll angle, left side up positive"),
    ("roll_accel_radps2", "rad/s2", "Roll acceleration"),
    ("tyre_force_fl_n", "N", "Vertical tyre force fl"),
    ("tyre_force_fr_n", "N", "Vertical tyre force fr"),
    ("tyre_force_rl_n", "N", "Vertical tyre force rl"),
    ("tyre_force_rr_n", "N", "Vertical tyre force rr"),
    (
        "damper_force_fl_n",
        "N",
        "Damper force fl, resisting compression positive",
    ),
    (
        "damper_force_fr_n",
        "N",
        "Damper force fr, resisting compression positive",
    ),
    (
        "damper_force_rl_n",
        "N",
        "Damper force rl, resisting compression positive",
    ),
    (
        "damper_force_rr_n",
        "N",
        "Damper force rr, resisting compression positive",
    ),
    ("wheel_fl_m", "m", "Wheel vertical position fl, from static"),
    ("wheel_fr_m", "m", "Wheel vertical position fr, from static"),
    ("wheel_rl_m", "m", "Wheel vertical position rl, from static"),
    ("wheel_rr_m", "m", "Wheel vertical position rr, from static"),
    ("current_eff_fl_a", "A", "Effective coil current fl"),
    ("current_eff_fr_a", "A", "Effective coil current fr"),
    ("current_eff_rl_a", "A", "Effective coil current rl"),
    ("current_eff_rr_a", "A", "Effective coil current rr"),
];

/// How many signals there are.
pub const SIGNAL_COUNT: usize = SIGNALS.len();

/// The index in [`SIGNALS`] of `name`.
pub fn signal(name: &str) -> Option<usize> {
    SIGNALS.iter().position(|(n, _, _)| *n == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::{Channel, CHANNELS};

    #[test]
    fn the_first_signals_are_the_sensor_channels_in_frame_order() {
        for (i, c) in Channel::ALL.iter().enumerate() {
            assert_eq!(SIGNALS[i].0, c.name());
        }
        assert_eq!(signal("speed_mps"), Some(12));
        const { assert!(SIGNAL_COUNT > CHANNELS) };
    }

    #[test]
    fn every_name_is_unique() {
        for (i, (n, _, _)) in SIGNALS.iter().enumerate() {
            assert_eq!(signal(n), Some(i), "{n}");
        }
    }
}

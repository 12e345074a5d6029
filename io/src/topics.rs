//! The recorded messages, one type per MCAP topic. Each is what the writer
//! serialises and what its JSON Schema is generated from (schemars), so a topic's
//! schema cannot drift from its messages. Times in the loop are nanoseconds; the
//! messages carry microseconds, and `None` (JSON null) where a cycle has no value.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use skyloop_core::channel::CHANNELS;

/// `/plant/state`: the plant's true state after the cycle's step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, JsonSchema)]
pub struct PlantState {
    /// Plant cycle.
    pub cycle: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Heave at the centre of gravity, up positive (m).
    pub heave_m: f64,
    /// Heave rate (m/s).
    pub heave_rate_mps: f64,
    /// Pitch, nose down positive (rad).
    pub pitch_rad: f64,
    /// Pitch rate (rad/s).
    pub pitch_rate_radps: f64,
    /// Roll, left side up positive (rad).
    pub roll_rad: f64,
    /// Roll rate (rad/s).
    pub roll_rate_radps: f64,
    /// Yaw rate, left positive (rad/s).
    pub yaw_rate_radps: f64,
    /// Heave acceleration (m/s^2).
    pub heave_accel_mps2: f64,
    /// Pitch acceleration (rad/s^2).
    pub pitch_accel_radps2: f64,
    /// Roll acceleration (rad/s^2).
    pub roll_accel_radps2: f64,
    /// Lateral acceleration (m/s^2).
    pub lateral_accel_mps2: f64,
    /// Wheel displacements, fl fr rl rr (m).
    pub wheel_m: [f64; 4],
    /// Suspension deflections from static, compression positive (m).
    pub deflection_m: [f64; 4],
    /// Damper forces, resisting compression positive (N).
    pub damper_force_n: [f64; 4],
    /// Tyre forces (N).
    pub tyre_force_n: [f64; 4],
    /// Effective (lagged) damper currents (A).
    pub current_eff_a: [f64; 4],
}

/// `/plant/sensors`: the sensor frame sent, one field per channel; a NaN reads
/// as null (JSON has no NaN), and `valid` has bit `i` set for delivered channel `i`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, JsonSchema)]
pub struct SensorFrameMsg {
    /// Plant cycle.
    pub cycle: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Valid bits in channel order.
    pub valid: u32,
    /// Body acceleration above the front-left wheel (m/s^2).
    pub accel_fl_mps2: Option<f64>,
    /// Front right (m/s^2).
    pub accel_fr_mps2: Option<f64>,
    /// Rear left (m/s^2).
    pub accel_rl_mps2: Option<f64>,
    /// Rear right (m/s^2).
    pub accel_rr_mps2: Option<f64>,
    /// Roll rate (rad/s).
    pub roll_rate_radps: Option<f64>,
    /// Pitch rate (rad/s).
    pub pitch_rate_radps: Option<f64>,
    /// Yaw rate (rad/s).
    pub yaw_rate_radps: Option<f64>,
    /// Deflection front left (m).
    pub deflection_fl_m: Option<f64>,
    /// Deflection front right (m).
    pub deflection_fr_m: Option<f64>,
    /// Deflection rear left (m).
    pub deflection_rl_m: Option<f64>,
    /// Deflection rear right (m).
    pub deflection_rr_m: Option<f64>,
    /// Lateral acceleration (m/s^2).
    pub lateral_accel_mps2: Option<f64>,
    /// Speed (m/s).
    pub speed_mps: Option<f64>,
    /// Road-wheel steering angle (rad).
    pub steer_angle_rad: Option<f64>,
}

impl SensorFrameMsg {
    /// The message of a frame's values in channel order.
    #[inline]
    pub fn of(cycle: u64, time_s: f64, values: &[f64; CHANNELS], valid: u32) -> Self {
        let v = |i: usize| values[i].is_finite().then_some(values[i]);
        SensorFrameMsg {
            cycle,
            time_s,
            valid,
            accel_fl_mps2: v(0),
            accel_fr_mps2: v(1),
            accel_rl_mps2: v(2),
            accel_rr_mps2: v(3),
            roll_rate_radps: v(4),
            pitch_rate_radps: v(5),
            yaw_rate_radps: v(6),
            deflection_fl_m: v(7),
            deflection_fr_m: v(8),
            deflection_rl_m: v(9),
            deflection_rr_m: v(10),
            lateral_accel_mps2: v(11),
            speed_mps: v(12),
            steer_angle_rad: v(13),
        }
    }
}

/// `/stimulus`: what the schedule's `[[stimulus]]` entries drove in the
/// cycle's step (JSON, recorded when the schedule has any). A sensor
/// stimulus shows in `/plant/sensors`, the frame as sent.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, JsonSchema)]
pub struct StimulusMsg {
    /// Plant cycle.
    pub cycle: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Bit `i` set: the schedule's stimulus `i` (file order) was in its window.
    pub active: u64,
    /// The road-wheel steering angle of the step, manoeuvre and stimuli together (rad).
    pub steer_angle_rad: f64,
    /// The road height offsets under the wheels, fl fr rl rr (m).
    pub road_offset_m: [f64; 4],
    /// The damper currents applied, commanded or overridden, fl fr rl rr (A).
    pub current_a: [f64; 4],
    /// The value each `tunable.*` stimulus asks for the frame of this cycle,
    /// in the controller's tunable order (`skyloop_controller::tune::TABLE`,
    /// its units): the controller takes it at its activation on that frame
    /// (every frame when it runs at the plant's rate); null for a tunable no
    /// stimulus drives this cycle.
    pub tunable: [Option<f64>; crate::messages::MAX_TUNABLES],
}

/// `/controller/command`: the command applied in the cycle's step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, JsonSchema)]
pub struct AppliedCommand {
    /// Plant cycle.
    pub cycle: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Damper currents applied (A).
    pub current_cmd_a: [f64; 4],
    /// The sensor cycle the applied command answered (null: none yet).
    pub answers_cycle: Option<u64>,
    /// That command's fail-safe code (0: control active).
    pub controller_failsafe: u8,
    /// The plant's own fail-safe (controller silent or link bad) held the passive current.
    pub plant_failsafe: bool,
}

/// `/timing`: the cycle's timing, and that of the last command taken up in it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, JsonSchema)]
pub struct CycleTiming {
    /// Plant cycle.
    pub cycle: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Wake-up latency (us).
    pub wake_latency_us: f64,
    /// Plant execution time (us).
    pub exec_us: f64,
    /// End-to-end latency of the last command taken up this cycle (us).
    pub e2e_latency_us: Option<f64>,
    /// The controller's execution time reported with it (us).
    pub controller_exec_us: Option<f64>,
    /// The sensor cycle it answers.
    pub taken_up_answers_cycle: Option<u64>,
    /// The controller task cycle that sent it.
    pub taken_up_task_cycle: Option<u64>,
    /// The controller's wake-up latency reported with it (us).
    pub controller_wake_latency_us: Option<f64>,
    /// Age of the applied command (cycles).
    pub command_age_cycles: u64,
    /// The frame due an answer was not answered in time.
    pub deadline_miss: bool,
}

/// `/plant/take_up`: one command the plant took up; its MCAP `publish_time` is the take-up instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, JsonSchema)]
pub struct TakeUp {
    /// Plant cycle in which it was taken up.
    pub cycle: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// The sensor cycle it answers.
    pub answers_cycle: u64,
    /// The controller task cycle that sent it (null where the transport does not say: CAN).
    pub task_cycle: Option<u64>,
    /// Its frame's publication to its take-up (us).
    pub e2e_latency_us: f64,
    /// The controller's execution time reported with it (us).
    pub controller_exec_us: Option<f64>,
    /// The controller's wake-up latency reported with it (us).
    pub controller_wake_latency_us: Option<f64>,
    /// Its damper currents (A).
    pub current_cmd_a: [f64; 4],
    /// Its fail-safe code.
    pub controller_failsafe: u8,
    /// Monotonic clock at the take-up (ns): the message's publish time, not a field.
    #[serde(skip)]
    #[schemars(skip)]
    pub taken_up_ns: u64,
    /// The last calibration change the command was computed with (0: none):
    /// what `/calibration` is written from, not a field.
    #[serde(skip)]
    #[schemars(skip)]
    pub calibration: u16,
}

/// `/calibration`: a change of a controller parameter through XCP, written
/// when the plant takes up the first command computed with it; or of a
/// residual signal of an ECU's bus (`MESSAGE.SIGNAL`), written with the plant
/// cycle whose frames first carried it (`task_cycle` null).
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct CalibrationEvent {
    /// The sensor cycle that command answers: the first frame the controller processed with the new value.
    pub cycle: u64,
    /// The controller task cycle that sent it (null where the transport does not say).
    pub task_cycle: Option<u64>,
    /// The plant cycle in which it was taken up.
    pub taken_up_cycle: u64,
    /// Simulated time of that plant cycle (s).
    pub time_s: f64,
    /// The slave's number of the change, from 1.
    pub seq: u32,
    /// The parameter, by its schedule name.
    pub parameter: String,
    /// Its value before.
    pub old: f64,
    /// Its value after.
    pub new: f64,
}

/// `/can/frames`: one CAN frame the plant sent or received, raw, as JSON.
///
/// For example `{"cycle":12,"id":288,"fd":false,"rx":true,"len":8,
/// "data":"0011aabbccddeeff","wall_ns":1700000000000012345}`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
pub struct CanFrameMsg {
    /// The plant cycle it was sent in, or the last cycle the plant had sent when it came in.
    pub cycle: u64,
    /// 11-bit identifier.
    pub id: u16,
    /// Whether it is a CAN FD frame.
    pub fd: bool,
    /// Its direction: false when the plant (the bench) sent it, true when it received it.
    pub rx: bool,
    /// Payload length (bytes).
    pub len: u8,
    /// The payload, `len` bytes as lower-case hex, two digits a byte.
    pub data: String,
    /// `CLOCK_REALTIME` (ns since the Unix epoch): the kernel's receive time of a
    /// received frame where it gave one, else the time it was sent or read.
    pub wall_ns: u64,
}

/// Nanoseconds to microseconds.
#[inline]
pub fn us(ns: i64) -> f64 {
    ns as f64 / 1e3
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyloop_core::channel::Channel;

    fn keys_and_required<T: Serialize + JsonSchema + Default>(
    ) -> (Vec<String>, Vec<String>, Vec<String>) {
        let schema = serde_json::to_value(schemars::schema_for!(T)).unwrap();
        let mut props: Vec<String> = schema["properties"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        let mut required: Vec<String> = schema["required"]
            .as_array()
            .map(|r| r.iter().map(|v| v.as_str().unwrap().to_string()).collect())
            .unwrap_or_default();
        let mut written: Vec<String> = serde_json::to_value(T::default())
            .unwrap()
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        props.sort();
        required.sort();
        written.sort();
        (props, required, written)
    }

    fn check<T: Serialize + JsonSchema + Default>() {
        let (props, required, written) = keys_and_required::<T>();
        assert_eq!(
            props,
            written,
            "{}: the schema's properties are the fields written",
            std::any::type_name::<T>()
        );
        let value = serde_json::to_value(T::default()).unwrap();
        for k in &required {
            assert!(!value[k].is_null(), "{k} is required and written");
        }
    }

    #[test]
    fn every_message_writes_exactly_its_schema() {
        check::<PlantState>();
        check::<SensorFrameMsg>();
        check::<AppliedCommand>();
        check::<CycleTiming>();
        check::<TakeUp>();
    }

    #[test]
    fn sensor_fields_are_the_channels_in_order() {
        let values: [f64; CHANNELS] = std::array::from_fn(|i| i as f64 + 0.5);
        let v = serde_json::to_value(SensorFrameMsg::of(7, 0.007, &values, 3)).unwrap();
        for (i, c) in Channel::ALL.iter().enumerate() {
            assert_eq!(v[c.name()].as_f64(), Some(i as f64 + 0.5), "{}", c.name());
        }
        let (props, _, _) = keys_and_required::<SensorFrameMsg>();
        assert_eq!(props.len(), CHANNELS + 3);
        let mut nan = values;
        nan[4] = f64::NAN;
        assert!(
            serde_json::to_value(SensorFrameMsg::of(7, 0.0, &nan, 0)).unwrap()["roll_rate_radps"]
                .is_null()
        );
    }
}

//! The protobuf twins of the recorded messages (`proto/skyloop.proto`,
//! compiled at build time), the conversions from the loop's records, and the
//! file descriptor set a reader needs to decode them.

#![allow(missing_docs)]

include!(concat!(env!("OUT_DIR"), "/skyloop.rs"));

use crate::record::topic;
use crate::topics;

/// The encoded `FileDescriptorSet` of `skyloop.proto`: every protobuf channel's schema.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/skyloop.fds.bin"));

/// The value a non-finite state is recorded as.
pub const NOT_FINITE: i32 = i32::MIN;

/// `v` in units of `1 / per_si` (for example `fx(heave_m, 1e6)` in micrometres),
/// rounded; beyond the range of 32 bits it saturates, and a non-finite value
/// becomes [`NOT_FINITE`].
#[inline]
pub fn fx(v: f64, per_si: f64) -> i32 {
    let x = (v * per_si).round();
    if !x.is_finite() {
        return NOT_FINITE;
    }
    x.clamp(NOT_FINITE as f64 + 1.0, i32::MAX as f64) as i32
}

/// An optional value in fixed point: absent (or non-finite) stays absent.
#[inline]
fn ofx(v: Option<f64>, per_si: f64) -> Option<i32> {
    v.filter(|x| x.is_finite()).map(|x| fx(x, per_si))
}

/// Fills `dst` with `src` in fixed point, reusing its allocation.
#[inline]
fn fill(dst: &mut Vec<i32>, src: &[f64], per_si: f64) {
    dst.clear();
    dst.extend(src.iter().map(|v| fx(*v, per_si)));
}

/// Micro (1e-6) per SI unit.
const U: f64 = 1e6;
/// Milli (1e-3) per SI unit.
const M: f64 = 1e3;
/// Nanoseconds per microsecond: the loop's timings are kept in microseconds.
const NS_PER_US: f64 = 1e3;

impl PlantState {
    /// Takes the values of `s`, keeping the vectors' allocations.
    pub fn set(&mut self, s: &topics::PlantState) {
        self.cycle = s.cycle;
        self.heave_um = fx(s.heave_m, U);
        self.heave_rate_umps = fx(s.heave_rate_mps, U);
        self.pitch_urad = fx(s.pitch_rad, U);
        self.pitch_rate_uradps = fx(s.pitch_rate_radps, U);
        self.roll_urad = fx(s.roll_rad, U);
        self.roll_rate_uradps = fx(s.roll_rate_radps, U);
        self.yaw_rate_uradps = fx(s.yaw_rate_radps, U);
        self.heave_accel_mmps2 = fx(s.heave_accel_mps2, M);
        self.pitch_accel_mradps2 = fx(s.pitch_accel_radps2, M);
        self.roll_accel_mradps2 = fx(s.roll_accel_radps2, M);
        self.lateral_accel_mmps2 = fx(s.lateral_accel_mps2, M);
        fill(&mut self.wheel_um, &s.wheel_m, U);
        fill(&mut self.deflection_um, &s.deflection_m, U);
        fill(&mut self.damper_force_n, &s.damper_force_n, 1.0);
        fill(&mut self.tyre_force_n, &s.tyre_force_n, 1.0);
        fill(&mut self.current_eff_ua, &s.current_eff_a, U);
    }
}

impl From<&topics::SensorFrameMsg> for SensorFrame {
    fn from(s: &topics::SensorFrameMsg) -> Self {
        SensorFrame {
            cycle: s.cycle,
            valid: s.valid,
            accel_fl_mmps2: ofx(s.accel_fl_mps2, M),
            accel_fr_mmps2: ofx(s.accel_fr_mps2, M),
            accel_rl_mmps2: ofx(s.accel_rl_mps2, M),
            accel_rr_mmps2: ofx(s.accel_rr_mps2, M),
            roll_rate_uradps: ofx(s.roll_rate_radps, U),
            pitch_rate_uradps: ofx(s.pitch_rate_radps, U),
            yaw_rate_uradps: ofx(s.yaw_rate_radps, U),
            deflection_fl_um: ofx(s.deflection_fl_m, U),
            deflection_fr_um: ofx(s.deflection_fr_m, U),
            deflection_rl_um: ofx(s.deflection_rl_m, U),
            deflection_rr_um: ofx(s.deflection_rr_m, U),
            lateral_accel_mmps2: ofx(s.lateral_accel_mps2, M),
            speed_mmps: ofx(s.speed_mps, M),
            steer_angle_urad: ofx(s.steer_angle_rad, U),
        }
    }
}

impl Command {
    /// Takes the values of `c`, keeping the vector's allocation.
    pub fn set(&mut self, c: &topics::AppliedCommand) {
        self.cycle = c.cycle;
        fill(&mut self.current_cmd_ua, &c.current_cmd_a, U);
        self.answers_cycle = c.answers_cycle;
        self.controller_failsafe = c.controller_failsafe as u32;
        self.plant_failsafe = c.plant_failsafe;
    }
}

impl From<&topics::CycleTiming> for Timing {
    fn from(t: &topics::CycleTiming) -> Self {
        Timing {
            cycle: t.cycle,
            wake_latency_ns: fx(t.wake_latency_us, NS_PER_US),
            exec_ns: fx(t.exec_us, NS_PER_US),
            e2e_latency_ns: ofx(t.e2e_latency_us, NS_PER_US),
            controller_exec_ns: ofx(t.controller_exec_us, NS_PER_US),
            taken_up_answers_cycle: t.taken_up_answers_cycle,
            taken_up_task_cycle: t.taken_up_task_cycle,
            controller_wake_latency_ns: ofx(t.controller_wake_latency_us, NS_PER_US),
            command_age_cycles: t.command_age_cycles,
            deadline_miss: t.deadline_miss,
        }
    }
}

impl TakeUp {
    /// Takes the values of `t`, keeping the vector's allocation.
    pub fn set(&mut self, t: &topics::TakeUp) {
        self.cycle = t.cycle;
        self.answers_cycle = t.answers_cycle;
        self.task_cycle = t.task_cycle;
        self.e2e_latency_ns = fx(t.e2e_latency_us, NS_PER_US);
        self.controller_exec_ns = ofx(t.controller_exec_us, NS_PER_US);
        self.controller_wake_latency_ns = ofx(t.controller_wake_latency_us, NS_PER_US);
        fill(&mut self.current_cmd_ua, &t.current_cmd_a, U);
        self.controller_failsafe = t.controller_failsafe as u32;
    }
}

/// A fixed-point field's suffix, the SI suffix of its JSON twin, and the factor between them.
const SUFFIXES: [(&str, &str, f64); 9] = [
    ("_umps", "_mps", 1e-6),
    ("_uradps", "_radps", 1e-6),
    ("_mmps2", "_mps2", 1e-3),
    ("_mradps2", "_radps2", 1e-3),
    ("_mmps", "_mps", 1e-3),
    ("_um", "_m", 1e-6),
    ("_urad", "_rad", 1e-6),
    ("_ua", "_a", 1e-6),
    ("_ns", "_us", 1e-3),
];

/// The JSON twin's name and value of a decoded protobuf field.
fn to_si(name: &str, v: serde_json::Value) -> (String, serde_json::Value) {
    use serde_json::Value;
    let Some((suffix, si, factor)) = SUFFIXES.iter().find(|(s, _, _)| name.ends_with(s)) else {
        return (name.to_string(), v);
    };
    let scale = |x: &Value| match x.as_i64() {
        Some(n) if n == NOT_FINITE as i64 => Value::from(f64::NAN),
        Some(n) => Value::from(n as f64 * factor),
        None => x.clone(),
    };
    let v = match &v {
        Value::Array(a) => Value::Array(a.iter().map(scale).collect()),
        x => scale(x),
    };
    (format!("{}{}", &name[..name.len() - suffix.len()], si), v)
}

/// A recorded message as JSON, whichever its encoding (`protobuf` or `json`, the
/// channel's message encoding), with the fields and SI units of [`crate::topics`]
/// (a protobuf message's fixed-point fields scaled back, and `time_s` from its
/// `log_time_ns`): for readers in Rust that handle both. None for an unknown
/// topic or a message that does not decode.
pub fn to_json(
    topic_name: &str,
    encoding: &str,
    data: &[u8],
    log_time_ns: u64,
) -> Option<serde_json::Value> {
    use prost::Message;
    if encoding == "json" {
        return serde_json::from_slice(data).ok();
    }
    fn v<T: Message + Default + serde::Serialize>(data: &[u8]) -> Option<serde_json::Value> {
        serde_json::to_value(T::decode(data).ok()?).ok()
    }
    let decoded = match topic_name {
        topic::PLANT_STATE => v::<PlantState>(data),
        topic::PLANT_SENSORS => v::<SensorFrame>(data),
        topic::CONTROLLER_COMMAND => v::<Command>(data),
        topic::TIMING => v::<Timing>(data),
        topic::PLANT_TAKE_UP => v::<TakeUp>(data),
        _ => None,
    }?;
    let serde_json::Value::Object(fields) = decoded else {
        return None;
    };
    let mut out: serde_json::Map<String, serde_json::Value> =
        fields.into_iter().map(|(k, v)| to_si(&k, v)).collect();
    out.insert(
        "time_s".into(),
        serde_json::Value::from(log_time_ns as f64 / 1e9),
    );
    Some(serde_json::Value::Object(out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn the_descriptor_set_names_every_message() {
        let fds = prost_types_free::names(FILE_DESCRIPTOR_SET);
        for m in ["PlantState", "SensorFrame", "Command", "Timing", "TakeUp"] {
            assert!(fds.contains(&m.to_string()), "{m} missing from {fds:?}");
        }
    }

    #[test]
    fn a_state_round_trips_to_its_json_twin_within_the_resolution() {
        let s = topics::PlantState {
            cycle: 9,
            time_s: 0.009,
            wheel_m: [0.001, -0.0123456, 3.0, 4.0],
            roll_rad: -0.01,
            heave_accel_mps2: f64::NAN,
            tyre_force_n: [4000.4, 0.0, -1.0, 1e12],
            ..Default::default()
        };
        let mut p = PlantState::default();
        p.set(&s);
        let bytes = p.encode_to_vec();
        let back = PlantState::decode(bytes.as_slice()).unwrap();
        assert_eq!(
            (back.cycle, back.roll_urad, back.wheel_um.as_slice()),
            (9, -10_000, &[1000, -12_346, 3_000_000, 4_000_000][..])
        );
        assert_eq!(back.heave_accel_mmps2, NOT_FINITE);
        assert_eq!(back.tyre_force_n, [4000, 0, -1, i32::MAX]);
        let j = to_json("/plant/state", "protobuf", &bytes, 9_000_000).unwrap();
        assert_eq!(j["time_s"], 0.009);
        assert!((j["wheel_m"][1].as_f64().unwrap() - -0.0123456).abs() <= 0.5e-6);
        assert!((j["roll_rad"].as_f64().unwrap() - -0.01).abs() <= 0.5e-6);
        assert!(
            j["heave_accel_mps2"].is_null(),
            "a non-finite value reads back as null: {j}"
        );
        assert!(j.get("wheel_um").is_none());
    }

    #[test]
    fn every_fixed_point_field_has_a_json_twin_of_the_same_name_in_si() {
        use schemars::schema_for;
        let names = |schema: schemars::Schema| -> Vec<String> {
            let mut v: Vec<String> = schema.as_value()["properties"]
                .as_object()
                .unwrap()
                .keys()
                .cloned()
                .collect();
            v.sort();
            v
        };
        let cases: [(&str, Vec<u8>, Vec<String>); 5] = [
            (
                "/plant/state",
                PlantState::default().encode_to_vec(),
                names(schema_for!(topics::PlantState)),
            ),
            (
                "/plant/sensors",
                SensorFrame {
                    accel_fl_mmps2: Some(0),
                    ..Default::default()
                }
                .encode_to_vec(),
                names(schema_for!(topics::SensorFrameMsg)),
            ),
            (
                "/controller/command",
                Command::default().encode_to_vec(),
                names(schema_for!(topics::AppliedCommand)),
            ),
            (
                "/timing",
                Timing::default().encode_to_vec(),
                names(schema_for!(topics::CycleTiming)),
            ),
            (
                "/plant/take_up",
                TakeUp::default().encode_to_vec(),
                names(schema_for!(topics::TakeUp)),
            ),
        ];
        for (topic, bytes, json_names) in cases {
            let j = to_json(topic, "protobuf", &bytes, 0).unwrap();
            let mut got: Vec<String> = j.as_object().unwrap().keys().cloned().collect();
            got.sort();
            assert_eq!(got, json_names, "{topic}");
        }
    }

    /// Message names in a descriptor set, read with prost's own wire decoding
    /// of `FileDescriptorSet { file: [FileDescriptorProto { message_type: [{ name }] }] }`.
    mod prost_types_free {
        #[derive(Clone, PartialEq, prost::Message)]
        struct Set {
            #[prost(message, repeated, tag = "1")]
            file: Vec<File>,
        }
        #[derive(Clone, PartialEq, prost::Message)]
        struct File {
            #[prost(message, repeated, tag = "4")]
            message_type: Vec<Descriptor>,
        }
        #[derive(Clone, PartialEq, prost::Message)]
        struct Descriptor {
            #[prost(string, optional, tag = "1")]
            name: Option<String>,
        }
        pub fn names(bytes: &[u8]) -> Vec<String> {
            use prost::Message;
            Set::decode(bytes)
                .unwrap()
                .file
                .into_iter()
                .flat_map(|f| f.message_type)
                .filter_map(|d| d.name)
                .collect()
        }
    }
}

//! The protobuf twins of the recorded messages (`proto/skyloop.proto`,
//! compiled at build time), the conversions from the loop's records, and the
//! file descriptor set a reader needs to decode them.

#![allow(missing_docs)]

include!(concat!(env!("OUT_DIR"), "/skyloop.rs"));

use crate::topics;

/// The encoded `FileDescriptorSet` of `skyloop.proto`: every protobuf channel's schema.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/skyloop.fds.bin"));

/// Copies `src` into `dst`, reusing its allocation.
#[inline]
fn fill(dst: &mut Vec<f32>, src: &[f64]) {
    dst.clear();
    dst.extend(src.iter().map(|v| *v as f32));
}

/// A value to 32 bits, kept absent where it is.
#[inline]
fn narrow(v: Option<f64>) -> Option<f32> {
    v.map(|x| x as f32)
}

impl PlantState {
    /// Takes the values of `s`, keeping the vectors' allocations.
    pub fn set(&mut self, s: &topics::PlantState) {
        self.cycle = s.cycle;
        self.time_s = s.time_s;
        self.heave_m = s.heave_m as f32;
        self.heave_rate_mps = s.heave_rate_mps as f32;
        self.pitch_rad = s.pitch_rad as f32;
        self.pitch_rate_radps = s.pitch_rate_radps as f32;
        self.roll_rad = s.roll_rad as f32;
        self.roll_rate_radps = s.roll_rate_radps as f32;
        self.yaw_rate_radps = s.yaw_rate_radps as f32;
        self.heave_accel_mps2 = s.heave_accel_mps2 as f32;
        self.pitch_accel_radps2 = s.pitch_accel_radps2 as f32;
        self.roll_accel_radps2 = s.roll_accel_radps2 as f32;
        self.lateral_accel_mps2 = s.lateral_accel_mps2 as f32;
        fill(&mut self.wheel_m, &s.wheel_m);
        fill(&mut self.deflection_m, &s.deflection_m);
        fill(&mut self.damper_force_n, &s.damper_force_n);
        fill(&mut self.tyre_force_n, &s.tyre_force_n);
        fill(&mut self.current_eff_a, &s.current_eff_a);
    }
}

impl From<&topics::SensorFrameMsg> for SensorFrame {
    fn from(s: &topics::SensorFrameMsg) -> Self {
        SensorFrame {
            cycle: s.cycle,
            time_s: s.time_s,
            valid: s.valid,
            accel_fl_mps2: narrow(s.accel_fl_mps2),
            accel_fr_mps2: narrow(s.accel_fr_mps2),
            accel_rl_mps2: narrow(s.accel_rl_mps2),
            accel_rr_mps2: narrow(s.accel_rr_mps2),
            roll_rate_radps: narrow(s.roll_rate_radps),
            pitch_rate_radps: narrow(s.pitch_rate_radps),
            yaw_rate_radps: narrow(s.yaw_rate_radps),
            deflection_fl_m: narrow(s.deflection_fl_m),
            deflection_fr_m: narrow(s.deflection_fr_m),
            deflection_rl_m: narrow(s.deflection_rl_m),
            deflection_rr_m: narrow(s.deflection_rr_m),
            lateral_accel_mps2: narrow(s.lateral_accel_mps2),
            speed_mps: narrow(s.speed_mps),
            steer_angle_rad: narrow(s.steer_angle_rad),
        }
    }
}

impl Command {
    /// Takes the values of `c`, keeping the vector's allocation.
    pub fn set(&mut self, c: &topics::AppliedCommand) {
        self.cycle = c.cycle;
        self.time_s = c.time_s;
        fill(&mut self.current_cmd_a, &c.current_cmd_a);
        self.answers_cycle = c.answers_cycle;
        self.controller_failsafe = c.controller_failsafe as u32;
        self.plant_failsafe = c.plant_failsafe;
    }
}

impl From<&topics::CycleTiming> for Timing {
    fn from(t: &topics::CycleTiming) -> Self {
        Timing {
            cycle: t.cycle,
            time_s: t.time_s,
            wake_latency_us: t.wake_latency_us as f32,
            exec_us: t.exec_us as f32,
            e2e_latency_us: narrow(t.e2e_latency_us),
            controller_exec_us: narrow(t.controller_exec_us),
            taken_up_answers_cycle: t.taken_up_answers_cycle,
            taken_up_task_cycle: t.taken_up_task_cycle,
            controller_wake_latency_us: narrow(t.controller_wake_latency_us),
            command_age_cycles: t.command_age_cycles,
            deadline_miss: t.deadline_miss,
        }
    }
}

impl TakeUp {
    /// Takes the values of `t`, keeping the vector's allocation.
    pub fn set(&mut self, t: &topics::TakeUp) {
        self.cycle = t.cycle;
        self.time_s = t.time_s;
        self.answers_cycle = t.answers_cycle;
        self.task_cycle = t.task_cycle;
        self.e2e_latency_us = t.e2e_latency_us as f32;
        self.controller_exec_us = narrow(t.controller_exec_us);
        self.controller_wake_latency_us = narrow(t.controller_wake_latency_us);
        fill(&mut self.current_cmd_a, &t.current_cmd_a);
        self.controller_failsafe = t.controller_failsafe as u32;
    }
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
    fn a_state_round_trips() {
        let s = topics::PlantState { cycle: 9, time_s: 0.009, wheel_m: [1.0, 2.0, 3.0, 4.0], roll_rad: -0.01, ..Default::default() };
        let mut p = PlantState::default();
        p.set(&s);
        let back = PlantState::decode(p.encode_to_vec().as_slice()).unwrap();
        assert_eq!((back.cycle, back.roll_rad, back.wheel_m.as_slice()), (9, -0.01f32, &[1.0f32, 2.0, 3.0, 4.0][..]));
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
            Set::decode(bytes).unwrap().file.into_iter().flat_map(|f| f.message_type).filter_map(|d| d.name).collect()
        }
    }
}

/// A recorded message as JSON, whichever its encoding (`protobuf` or `json`, the
/// channel's message encoding), with the fields of [`crate::topics`]: for
/// readers in Rust that handle both. None for an unknown topic or a message
/// that does not decode.
pub fn to_json(topic: &str, encoding: &str, data: &[u8]) -> Option<serde_json::Value> {
    use prost::Message;
    if encoding == "json" {
        return serde_json::from_slice(data).ok();
    }
    fn v<T: Message + Default + serde::Serialize>(data: &[u8]) -> Option<serde_json::Value> {
        serde_json::to_value(T::decode(data).ok()?).ok()
    }
    match topic {
        "/plant/state" => v::<PlantState>(data),
        "/plant/sensors" => v::<SensorFrame>(data),
        "/controller/command" => v::<Command>(data),
        "/timing" => v::<Timing>(data),
        "/plant/take_up" => v::<TakeUp>(data),
        _ => None,
    }
}

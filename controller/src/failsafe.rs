//! The fail-safe: a semi-active suspension must still work as a passive one when
//! control fails (paper, section 1).
//!
//! Every cycle's input is checked: a channel not delivered (valid bit cleared),
//! NaN or infinite, or outside its physical range; an alive counter that did not
//! advance for `frozen_cycles` cycles; no fresh frame for `timeout_cycles`. Any of
//! them switches the output to the fixed `passive_current_a` and flags it; control
//! comes back after `recover_cycles` consecutive good cycles. A frame whose
//! end-to-end check failed on the bus (corrupt, repeated, lost) counts as bad.

use skyloop_core::channel::{Channel, SensorFrame, CHANNELS};
use skyloop_core::failsafe::FailsafeCode;

/// Why the fail-safe is engaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// A channel was not delivered.
    Dropout(Channel),
    /// A channel read NaN or infinity.
    NotFinite(Channel),
    /// A channel read outside its physical range.
    OutOfRange(Channel),
    /// The alive counter stopped advancing.
    FrozenAliveCounter,
    /// No fresh frame arrived in time.
    Timeout,
    /// The link's end-to-end check failed (corrupt, repeated or lost frames).
    Link,
}

impl Fault {
    /// The code a command carries on the wire and in recordings.
    pub fn code(self) -> FailsafeCode {
        match self {
            Fault::Dropout(_) => FailsafeCode::Dropout,
            Fault::NotFinite(_) => FailsafeCode::NotFinite,
            Fault::OutOfRange(_) => FailsafeCode::OutOfRange,
            Fault::FrozenAliveCounter => FailsafeCode::FrozenAliveCounter,
            Fault::Timeout => FailsafeCode::Timeout,
            Fault::Link => FailsafeCode::Link,
        }
    }
}

/// Fail-safe settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeParams {
    /// The fixed current of passive mode (A).
    pub passive_current_a: f64,
    /// Cycles without a fresh frame before it engages.
    pub timeout_cycles: u32,
    /// Cycles of an unchanged alive counter before it engages.
    pub frozen_cycles: u32,
    /// Good cycles in a row before control resumes.
    pub recover_cycles: u32,
}

impl Default for FailsafeParams {
    fn default() -> Self {
        FailsafeParams {
            passive_current_a: 0.3,
            timeout_cycles: 5,
            frozen_cycles: 3,
            recover_cycles: 20,
        }
    }
}

/// The largest magnitude each channel can physically read, in [`Channel::ALL`] order.
pub const CHANNEL_LIMITS: [f64; CHANNELS] = [
    100.0, 100.0, 100.0, 100.0, // accelerometers: 10 g
    5.0, 5.0, 5.0, // gyro (rad/s)
    0.5, 0.5, 0.5, 0.5,   // deflection (m)
    30.0,  // lateral acceleration (m/s^2)
    100.0, // speed (m/s)
    1.0,   // road-wheel steer (rad)
];

/// One cycle's input to the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerInput {
    /// The latest sensor frame.
    pub frame: SensorFrame,
    /// The sender's alive counter for that frame.
    pub alive_counter: u8,
    /// Whether the frame arrived this cycle (false: the last one is repeated).
    pub fresh: bool,
    /// The transport's end-to-end check passed for this frame (always true on shared memory).
    pub link_ok: bool,
}

/// The fail-safe monitor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Failsafe {
    p: FailsafeParams,
    last_alive: Option<u8>,
    frozen: u32,
    stale: u32,
    good: u32,
    engaged: Option<Fault>,
}

impl Failsafe {
    /// A monitor with control active until the first fault.
    pub fn new(p: FailsafeParams) -> Self {
        Failsafe {
            p,
            last_alive: None,
            frozen: 0,
            stale: 0,
            good: p.recover_cycles,
            engaged: None,
        }
    }

    /// The first fault in this cycle's input, if any.
    fn check(&mut self, input: &ControllerInput, channels: bool) -> Option<Fault> {
        if input.fresh {
            self.stale = 0;
        } else {
            self.stale += 1;
        }
        if self.stale >= self.p.timeout_cycles {
            return Some(Fault::Timeout);
        }
        if input.fresh {
            if self.last_alive == Some(input.alive_counter) {
                self.frozen += 1;
            } else {
                self.frozen = 0;
            }
            self.last_alive = Some(input.alive_counter);
        }
        if self.frozen >= self.p.frozen_cycles {
            return Some(Fault::FrozenAliveCounter);
        }
        if !input.link_ok {
            return Some(Fault::Link);
        }
        if !channels {
            return None;
        }
        let f = &input.frame;
        for (i, &c) in Channel::ALL.iter().enumerate() {
            let v = f.values[i];
            if !f.is_valid(c) {
                return Some(Fault::Dropout(c));
            }
            if !v.is_finite() {
                return Some(Fault::NotFinite(c));
            }
            if v.abs() > CHANNEL_LIMITS[i] {
                return Some(Fault::OutOfRange(c));
            }
        }
        None
    }

    /// Updates with this cycle's input; returns the fault that holds the fail-safe
    /// engaged, or `None` when control may act.
    pub fn update(&mut self, input: &ControllerInput) -> Option<Fault> {
        self.update_judging(input, true)
    }

    /// [`Failsafe::update`], judging each channel (dropout, non-finite, out of
    /// range) only when `channels`: a law that judges its channels itself
    /// (a virtual ECU) has only the link watched.
    pub fn update_judging(&mut self, input: &ControllerInput, channels: bool) -> Option<Fault> {
        match self.check(input, channels) {
            Some(f) => {
                self.good = 0;
                self.engaged = Some(f);
            }
            None => {
                self.good = self.good.saturating_add(1);
                if self.good >= self.p.recover_cycles {
                    self.engaged = None;
                }
            }
        }
        self.engaged
    }

    /// The fixed passive-mode current (A).
    pub fn passive_current_a(&self) -> f64 {
        self.p.passive_current_a
    }

    /// A new passive-mode current (A), held from the next fault on (and at once while one holds).
    pub fn set_passive_current_a(&mut self, current_a: f64) {
        self.p.passive_current_a = current_a;
    }
}

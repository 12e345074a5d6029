//! The sensor frame: fourteen channels in a fixed order, each named with its SI unit.

/// Number of sensor channels.
pub const CHANNELS: usize = 14;

/// One channel of the sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Channel {
    /// Body vertical acceleration above the front-left wheel (m/s^2).
    AccelFl,
    /// Body vertical acceleration above the front-right wheel (m/s^2).
    AccelFr,
    /// Body vertical acceleration above the rear-left wheel (m/s^2).
    AccelRl,
    /// Body vertical acceleration above the rear-right wheel (m/s^2).
    AccelRr,
    /// Roll rate (rad/s).
    RollRate,
    /// Pitch rate (rad/s).
    PitchRate,
    /// Yaw rate (rad/s).
    YawRate,
    /// Suspension deflection front-left, compression positive (m).
    DeflectionFl,
    /// Suspension deflection front-right (m).
    DeflectionFr,
    /// Suspension deflection rear-left (m).
    DeflectionRl,
    /// Suspension deflection rear-right (m).
    DeflectionRr,
    /// Lateral acceleration (m/s^2).
    LateralAccel,
    /// Vehicle speed (m/s).
    Speed,
    /// Road-wheel steering angle (rad).
    SteerAngle,
}

impl Channel {
    /// All channels in frame order.
    pub const ALL: [Channel; CHANNELS] = [
        Channel::AccelFl,
        Channel::AccelFr,
        Channel::AccelRl,
        Channel::AccelRr,
        Channel::RollRate,
        Channel::PitchRate,
        Channel::YawRate,
        Channel::DeflectionFl,
        Channel::DeflectionFr,
        Channel::DeflectionRl,
        Channel::DeflectionRr,
        Channel::LateralAccel,
        Channel::Speed,
        Channel::SteerAngle,
    ];

    /// The channel's name in parameter files and recordings.
    pub fn name(self) -> &'static str {
        match self {
            Channel::AccelFl => "accel_fl_mps2",
            Channel::AccelFr => "accel_fr_mps2",
            Channel::AccelRl => "accel_rl_mps2",
            Channel::AccelRr => "accel_rr_mps2",
            Channel::RollRate => "roll_rate_radps",
            Channel::PitchRate => "pitch_rate_radps",
            Channel::YawRate => "yaw_rate_radps",
            Channel::DeflectionFl => "deflection_fl_m",
            Channel::DeflectionFr => "deflection_fr_m",
            Channel::DeflectionRl => "deflection_rl_m",
            Channel::DeflectionRr => "deflection_rr_m",
            Channel::LateralAccel => "lateral_accel_mps2",
            Channel::Speed => "speed_mps",
            Channel::SteerAngle => "steer_angle_rad",
        }
    }

    /// The channel named `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.name() == name)
    }
}

/// One sample of every channel, in [`Channel::ALL`] order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    /// Time of the sample (s).
    pub time_s: f64,
    /// Channel values, SI units as named by [`Channel::name`].
    pub values: [f64; CHANNELS],
    /// Bit `i` set when channel `i` delivered a value.
    pub valid: u32,
}

impl SensorFrame {
    /// The value of one channel.
    pub fn get(&self, c: Channel) -> f64 {
        self.values[c as usize]
    }

    /// Whether a channel delivered a value.
    pub fn is_valid(&self, c: Channel) -> bool {
        self.valid & (1 << c as usize) != 0
    }
}

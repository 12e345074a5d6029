//! Why a fail-safe holds the passive current: the code a command carries on
//! shared memory, on CAN and in recordings.

/// A fail-safe code: the reason control is suspended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum FailsafeCode {
    /// A channel was not delivered (its valid bit is cleared).
    Dropout = 1,
    /// A channel read NaN or infinity.
    NotFinite = 2,
    /// A channel read outside its physical range.
    OutOfRange = 3,
    /// The sender's alive counter stopped advancing.
    FrozenAliveCounter = 4,
    /// No fresh frame arrived in time.
    Timeout = 5,
    /// The link's end-to-end check failed (corrupt, repeated, lost or stale frames).
    Link = 6,
}

impl FailsafeCode {
    /// Every code, in number order.
    pub const ALL: [FailsafeCode; 6] = [
        FailsafeCode::Dropout,
        FailsafeCode::NotFinite,
        FailsafeCode::OutOfRange,
        FailsafeCode::FrozenAliveCounter,
        FailsafeCode::Timeout,
        FailsafeCode::Link,
    ];

    /// The number on the wire (0 is "control active", never a code).
    pub fn number(self) -> u8 {
        self as u8
    }

    /// The code for a wire number; `None` for 0 (control active) and unknown numbers.
    pub fn from_number(n: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.number() == n)
    }

    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            FailsafeCode::Dropout => "dropout",
            FailsafeCode::NotFinite => "not_finite",
            FailsafeCode::OutOfRange => "out_of_range",
            FailsafeCode::FrozenAliveCounter => "frozen_alive_counter",
            FailsafeCode::Timeout => "timeout",
            FailsafeCode::Link => "link",
        }
    }
}

/// The wire number of an optional code: 0 while control is active.
pub fn wire_number(code: Option<FailsafeCode>) -> u8 {
    code.map(FailsafeCode::number).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip_and_zero_is_no_code() {
        for c in FailsafeCode::ALL {
            assert_eq!(FailsafeCode::from_number(c.number()), Some(c));
        }
        assert_eq!(FailsafeCode::from_number(0), None);
        assert_eq!(FailsafeCode::from_number(7), None);
        assert_eq!(wire_number(None), 0);
    }
}

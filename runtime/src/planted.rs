//! Regressions planted on purpose, for the tests that show the realtime
//! verdicts catch them (`schedules/regression`): each is what a bug in
//! skyloop's own pacing, link or slot would do, on no injected schedule, so
//! that nothing a run measures explains it.
//!
//! `SKYLOOP_TEST_REGRESSION` names them, comma-separated; the nodes read it
//! once at start. Unset (every real run), nothing is planted.

/// The variable that plants them.
pub const VAR: &str = "SKYLOOP_TEST_REGRESSION";

/// Which regressions are planted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Planted {
    /// `controller_sleep`: the controller waits 300 us after stamping its
    /// command's send time, on one period in ten.
    pub controller_sleep: bool,
    /// `late_publish`: the plant publishes each frame 400 us after it is ready.
    pub late_publish: bool,
    /// `drop_command`: the plant's slot drops every 20th command it receives.
    pub drop_command: bool,
    /// `lose_sensor`: the controller's CAN socket loses 16 frames' worth of
    /// sensor messages in a row, from the last message of the
    /// [`LOSE_SENSOR_FRAME`]th frame on, counted as the kernel counts a full
    /// queue's drops: what a controller stalled past its socket's queue sees,
    /// made certain. On classic CAN (a frame in several messages) the frame
    /// 16 later then completes what that frame began (one alive counter): a
    /// frame mixed from two; on CAN FD 16 frames are lost whole.
    pub lose_sensor: bool,
}

/// The frame (counted from 1 as the controller receives them) whose last
/// message `lose_sensor` loses first.
pub const LOSE_SENSOR_FRAME: u64 = 200;
/// Frames' worth of messages `lose_sensor` loses.
pub const LOSE_SENSOR_FRAMES: u64 = 16;

/// How long `controller_sleep` waits (ns).
pub const CONTROLLER_SLEEP_NS: u64 = 300_000;
/// How late `late_publish` publishes (ns).
pub const LATE_PUBLISH_NS: u64 = 400_000;

impl Planted {
    /// What the environment plants; an unknown name is an error naming it.
    pub fn from_env() -> Result<Planted, String> {
        match std::env::var(VAR) {
            Ok(v) => Planted::parse(&v),
            Err(_) => Ok(Planted::default()),
        }
    }

    /// Parses a comma-separated list.
    pub fn parse(list: &str) -> Result<Planted, String> {
        let mut p = Planted::default();
        for name in list.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            match name {
                "controller_sleep" => p.controller_sleep = true,
                "late_publish" => p.late_publish = true,
                "drop_command" => p.drop_command = true,
                "lose_sensor" => p.lose_sensor = true,
                other => {
                    return Err(format!(
                        "{VAR}: `{other}` is no planted regression (controller_sleep, late_publish, drop_command, lose_sensor)"
                    ))
                }
            }
        }
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_read_and_an_unknown_one_is_refused() {
        assert_eq!(
            Planted::parse("late_publish, drop_command").unwrap(),
            Planted {
                late_publish: true,
                drop_command: true,
                ..Planted::default()
            }
        );
        assert_eq!(Planted::parse("").unwrap(), Planted::default());
        assert!(Planted::parse("slow").unwrap_err().contains("`slow`"));
    }
}

//! Every bound a schedule's numbers must keep, in one place with its reason.
//! A value outside is refused at load with file:line:key, never clamped.

/// The plant's step period (ns): the model is integrated at a fixed 1 ms.
pub const PLANT_PERIOD_NS: u64 = 1_000_000;
/// The plant's step period (s): the same 1 ms, written as the literal the
/// integrators use so that no rounding of `1e6 * 1e-9` enters the physics.
pub const PLANT_STEP_S: f64 = 1e-3;
/// The plant's step period (us), as schedules write it.
pub const PLANT_PERIOD_US: u64 = PLANT_PERIOD_NS / 1000;

/// Shortest run (s): one plant step.
pub const DURATION_MIN_S: f64 = 1e-3;
/// Longest run (s): an hour of simulated time, 3.6 million cycles.
pub const DURATION_MAX_S: f64 = 3600.0;
/// Cycles of the longest run: the end of any cycle window.
pub const CYCLES_MAX: u64 = 3_600_000;

/// Highest road speed (km/h): 60 m/s, beyond any bus.
pub const SPEED_MAX_KMH: f64 = 216.0;
/// Farthest position on a road (m): the longest run at the highest speed.
pub const ROAD_MAX_M: f64 = 216_000.0;
/// Largest bump height, pothole depth or sine amplitude (m): a wheel's travel.
pub const ROAD_EVENT_MAX_M: f64 = 0.5;

/// Longest controller period (us): a controller slower than 1 Hz does not control a suspension.
pub const TASK_PERIOD_MAX_US: u64 = 1_000_000;
/// SCHED_FIFO priorities Linux offers.
pub const PRIORITY_MIN: u8 = 1;
/// SCHED_FIFO priorities Linux offers.
pub const PRIORITY_MAX: u8 = 99;
/// Longest recorder drain period (us): the queue holds 32 s, a drain every second keeps it far from full.
pub const LOGGER_PERIOD_MAX_US: u64 = 1_000_000;

/// Longest injected execution delay or CAN frame delay (us): 100 periods.
pub const DELAY_MAX_US: u64 = 100_000;
/// Most `[[inject]]` or `[[can.fault]]` entries: each is looked up every cycle.
pub const MAX_ENTRIES: usize = 64;
/// Longest CAN staleness limit (us): one second.
pub const STALE_MAX_US: u64 = 1_000_000;

/// How long the nodes may take to report ready, and a node to see the start (ns).
pub const START_TIMEOUT_NS: u64 = 30_000_000_000;

/// Most cycles any fail-safe or timeout counter may be set to: 10 s at 1 kHz.
pub const COUNTER_MAX_CYCLES: u64 = 10_000;

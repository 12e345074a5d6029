//! `[realtime]` and `[[inject]]`: the task table, the overrun policy, and
//! faults injected into the tasks.

use serde::{Deserialize, Serialize};
use skyloop_core::params::{Checker, ParamError};

use super::limits::*;

/// One task of the task table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Task {
    /// Period (ns).
    pub period_ns: u64,
    /// Offset of its wake-ups from the common time base (ns).
    pub phase_ns: u64,
    /// SCHED_FIFO priority.
    pub priority: u8,
    /// CPU to pin to.
    pub cpu: Option<usize>,
}

/// What wakes the controller task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// Its own period and phase on the wall clock (default): a frame waits for the phase.
    #[default]
    Time,
    /// The arrival of its sensor frame, signalled by an iceoryx2 event: the
    /// end-to-end latency is then the round trip plus compute. Shared memory only.
    Frame,
}

/// What to do when a cycle overruns its period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overrun {
    /// Skip the missed wake-ups and count them (default).
    Skip,
    /// Run the missed cycles back to back until caught up.
    CatchUp,
    /// Stop the run after this many consecutive misses.
    Stop(u32),
}

/// An injected execution delay: `extra_ns` more on cycles `from..=to` of a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Delay {
    /// Extra execution time (ns).
    pub extra_ns: u64,
    /// First cycle.
    pub from_cycle: u64,
    /// Last cycle.
    pub to_cycle: u64,
}

impl Delay {
    /// The extra time on `cycle` (ns).
    #[inline]
    pub fn at(delays: &[Delay], cycle: u64) -> u64 {
        delays
            .iter()
            .filter(|d| (d.from_cycle..=d.to_cycle).contains(&cycle))
            .map(|d| d.extra_ns)
            .sum()
    }
}

/// The real-time part of a schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Realtime {
    /// The plant task (1 kHz).
    pub plant: Task,
    /// The controller task.
    pub controller: Task,
    /// What wakes the controller task.
    pub controller_trigger: Trigger,
    /// How often the recorder drains its queue (ns).
    pub logger_period_ns: u64,
    /// Overrun policy.
    pub overrun: Overrun,
    /// Cycles without a command before the plant applies the passive current.
    pub command_timeout_cycles: u32,
    /// Delays injected into the plant task.
    pub plant_delays: Vec<Delay>,
    /// Delays injected into the controller task.
    pub controller_delays: Vec<Delay>,
    /// The controller task kills its own process at this period (`[[inject]] kind = "kill"`).
    pub controller_kill_at: Option<u64>,
    /// How long a realtime run first measures the machine's own wake-up latency (s; 0: not at all).
    pub floor_s: f64,
}

impl Realtime {
    /// Plant frames per controller period.
    pub fn ratio(&self) -> u64 {
        self.controller.period_ns / self.plant.period_ns
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum OverrunName {
    Skip,
    CatchUp,
    Stop,
}

/// The `[realtime]` table.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRealtime {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    overrun: Option<OverrunName>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stop_after_misses: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    command_timeout_cycles: Option<u32>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    task: Vec<RawTask>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    floor_s: Option<f64>,
}

/// A `[[realtime.task]]` entry, by its `name`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case", deny_unknown_fields)]
enum RawTask {
    Plant {
        period_us: u64,
        #[serde(default)]
        phase_us: u64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        priority: Option<u8>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cpu: Option<usize>,
    },
    Controller {
        period_us: u64,
        #[serde(default)]
        phase_us: u64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        priority: Option<u8>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cpu: Option<usize>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        trigger: Option<Trigger>,
    },
    Logger {
        period_us: u64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum TaskName {
    Plant,
    Controller,
}

/// An `[[inject]]` entry, by its `kind`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub(crate) enum RawInject {
    /// Extra execution time in a task.
    Delay {
        task: TaskName,
        extra_us: u64,
        from_cycle: u64,
        to_cycle: u64,
    },
    /// The controller process kills itself (SIGKILL) at its period `at_cycle`.
    Kill { task: TaskName, at_cycle: u64 },
}

/// Microseconds to nanoseconds after a range check, so the product cannot overflow.
pub fn us_to_ns(c: &Checker<'_>, key: &str, v: u64, lo: u64, hi: u64) -> Result<u64, ParamError> {
    c.count(key, v, lo, hi)?
        .checked_mul(1000)
        .ok_or_else(|| c.error(key, "is too large"))
}

/// A cycle window `from..=to` within the longest run.
pub fn window(c: &Checker<'_>, from: u64, to: u64) -> Result<(u64, u64), ParamError> {
    c.count("from_cycle", from, 0, CYCLES_MAX)?;
    c.count("to_cycle", to, from, CYCLES_MAX).map_err(|_| {
        c.error(
            "to_cycle",
            format!("must lie in [from_cycle, {CYCLES_MAX}], got {to}"),
        )
    })?;
    Ok((from, to))
}

fn online_cpus() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

fn task(
    c: &Checker<'_>,
    period_us: u64,
    phase_us: u64,
    priority: Option<u8>,
    cpu: Option<usize>,
    default_priority: u8,
) -> Result<Task, ParamError> {
    let period_ns = us_to_ns(
        c,
        "period_us",
        period_us,
        PLANT_PERIOD_US,
        TASK_PERIOD_MAX_US,
    )?;
    if period_us % PLANT_PERIOD_US != 0 {
        return Err(c.error(
            "period_us",
            format!(
                "must be a whole multiple of the plant's {PLANT_PERIOD_US} us, got {period_us}"
            ),
        ));
    }
    let phase_ns = us_to_ns(c, "phase_us", phase_us, 0, period_us - 1)?;
    let priority = c.count(
        "priority",
        priority.unwrap_or(default_priority) as u64,
        PRIORITY_MIN as u64,
        PRIORITY_MAX as u64,
    )? as u8;
    let cpus = online_cpus();
    if let Some(k) = cpu {
        if k >= cpus {
            return Err(c.error(
                "cpu",
                format!("this machine has CPUs 0 to {}, got {k}", cpus - 1),
            ));
        }
    }
    Ok(Task {
        period_ns,
        phase_ns,
        priority,
        cpu,
    })
}

impl RawRealtime {
    /// Checks the table and the injects.
    pub fn check(&self, c: &Checker<'_>, inject: &[RawInject]) -> Result<Realtime, ParamError> {
        let rc = c.table("realtime");
        // The two tasks on the two cores of a small bench PC, plant first.
        let last_cpu = online_cpus().saturating_sub(1);
        let mut plant = Task {
            period_ns: PLANT_PERIOD_NS,
            phase_ns: 0,
            priority: 80,
            cpu: Some(1.min(last_cpu)),
        };
        let mut controller = Task {
            period_ns: PLANT_PERIOD_NS,
            phase_ns: 200_000,
            priority: 79,
            cpu: Some(0),
        };
        // The recorder drains its queue every 10 ms unless told otherwise.
        let mut logger_period_ns = 10_000_000;
        let mut controller_trigger = Trigger::Time;
        for (k, t) in self.task.iter().enumerate() {
            let tc = rc.table(&format!("task[{k}]"));
            match *t {
                RawTask::Plant {
                    period_us,
                    phase_us,
                    priority,
                    cpu,
                } => {
                    if period_us != PLANT_PERIOD_US {
                        return Err(tc.error("period_us", format!("the plant steps at 1 kHz: its period is {PLANT_PERIOD_US} us, got {period_us}")));
                    }
                    plant = task(&tc, period_us, phase_us, priority, cpu, 80)?;
                }
                RawTask::Controller {
                    period_us,
                    phase_us,
                    priority,
                    cpu,
                    trigger,
                } => {
                    controller = task(&tc, period_us, phase_us, priority, cpu, 79)?;
                    controller_trigger = trigger.unwrap_or_default();
                }
                RawTask::Logger { period_us } => {
                    logger_period_ns =
                        us_to_ns(&tc, "period_us", period_us, 1000, LOGGER_PERIOD_MAX_US)?
                }
            }
        }
        let overrun = match self.overrun.unwrap_or(OverrunName::Skip) {
            OverrunName::Skip => Overrun::Skip,
            OverrunName::CatchUp => Overrun::CatchUp,
            OverrunName::Stop => Overrun::Stop(rc.count(
                "stop_after_misses",
                self.stop_after_misses.unwrap_or(10) as u64,
                1,
                COUNTER_MAX_CYCLES,
            )? as u32),
        };
        if self.stop_after_misses.is_some() && !matches!(overrun, Overrun::Stop(_)) {
            return Err(rc.error("stop_after_misses", "is for overrun = \"stop\" only"));
        }
        if inject.len() > MAX_ENTRIES {
            return Err(c.error(
                "inject",
                format!("at most {MAX_ENTRIES} entries, got {}", inject.len()),
            ));
        }
        let (mut plant_delays, mut controller_delays) = (Vec::new(), Vec::new());
        let mut controller_kill_at = None;
        for (k, i) in inject.iter().enumerate() {
            let ic = c.table(&format!("inject[{k}]"));
            match *i {
                RawInject::Delay {
                    task,
                    extra_us,
                    from_cycle,
                    to_cycle,
                } => {
                    let (from_cycle, to_cycle) = window(&ic, from_cycle, to_cycle)?;
                    let d = Delay {
                        extra_ns: us_to_ns(&ic, "extra_us", extra_us, 1, DELAY_MAX_US)?,
                        from_cycle,
                        to_cycle,
                    };
                    match task {
                        TaskName::Plant => plant_delays.push(d),
                        TaskName::Controller => controller_delays.push(d),
                    }
                }
                RawInject::Kill { task, at_cycle } => {
                    if task != TaskName::Controller {
                        return Err(ic.error(
                            "task",
                            "only the controller can be killed: the plant's death ends the run",
                        ));
                    }
                    if controller_kill_at.is_some() {
                        return Err(ic.error("kind", "the controller can be killed once"));
                    }
                    controller_kill_at = Some(ic.count("at_cycle", at_cycle, 0, CYCLES_MAX)?);
                }
            }
        }
        Ok(Realtime {
            plant,
            controller,
            controller_trigger,
            logger_period_ns,
            overrun,
            command_timeout_cycles: rc.count(
                "command_timeout_cycles",
                self.command_timeout_cycles.unwrap_or(20) as u64,
                1,
                COUNTER_MAX_CYCLES,
            )? as u32,
            plant_delays,
            controller_delays,
            controller_kill_at,
            // One second of probing gives a thousand wake-ups: enough for a p99.
            floor_s: rc.within("floor_s", self.floor_s.unwrap_or(1.0), 0.0, 60.0)?,
        })
    }
}

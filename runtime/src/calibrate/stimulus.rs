//! `tunable.*` stimuli at the controller: a schedule's automated parameter
//! sweep, applied at the activation boundaries a calibration takes effect at.
//!
//! Before the activation that processes the frame of plant cycle `k`,
//! [`TunableStimuli::apply`] gives each driven tunable its value at `k`: the
//! last stimulus (file order) whose window holds `k`, or else its value
//! without the stimuli. It calls the law only when those bits differ from
//! what the law holds, so a constant step is one change and the window's end
//! one more, back. A change from outside (an XCP calibration, a session's
//! `set`) goes through [`Outside`]: it becomes the value without the stimuli,
//! and where a window holds the tunable the stimulus sets it again before the
//! same frame, so the stimulus wins inside its window. The same code runs in
//! the controller node (lockstep and realtime), in one process (`simulate`,
//! a session) and in a replay, which so computes every stimulus again from
//! the resolved schedule; the kept calibrations it applies are only those
//! from outside.
//!
//! A schedule's law takes every tunable its stimuli drive (the schedule's
//! load refuses the others); a law given at run time instead
//! (`simulate --controller`, `compare`'s laws) that has not one leaves that
//! stimulus doing nothing, as a calibration of it would.
//!
//! Everything is set up by [`TunableStimuli::new`]: `apply` allocates
//! nothing and takes no lock.

use skyloop_controller::tune::{self, TUNABLES};
use skyloop_schedule::stimulus::Target;
use skyloop_schedule::{Schedule, Stimulus};

use super::Tunable;

/// The schedule's `tunable.*` stimuli and what the law holds of the tunables they drive.
#[derive(Debug, Clone, Default)]
pub struct TunableStimuli {
    /// The tunable stimuli in file order, with the tunable each drives.
    list: Vec<(Stimulus, usize)>,
    /// Bit `i` set: some stimulus drives tunable `i`.
    driven: u32,
    /// Each tunable's value without the stimuli: the schedule's, or the last change from outside.
    base: [f64; TUNABLES],
    /// What the law holds now, for the driven tunables.
    held: [f64; TUNABLES],
    /// Changes made (each window's values and returns).
    changes: u64,
}

impl TunableStimuli {
    /// The tunable stimuli of `schedule`, its controller holding its own parameters.
    pub fn new(schedule: &Schedule) -> Self {
        let values = tune::values(&schedule.controller_params);
        let mut s = TunableStimuli {
            list: Vec::new(),
            driven: 0,
            base: values,
            held: values,
            changes: 0,
        };
        for st in &schedule.stimuli.list {
            if let Target::Tunable(i) = st.target {
                s.list.push((st.clone(), i));
                s.driven |= 1 << i;
            }
        }
        s
    }

    /// Whether the schedule has none.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Before the activation that processes the frame of plant cycle
    /// `frame_cycle`: sets each driven tunable of `task` to its value there.
    #[inline]
    pub fn apply(&mut self, task: &mut impl Tunable, frame_cycle: u64) {
        if self.driven == 0 {
            return;
        }
        let mut want = self.base;
        for (s, i) in &self.list {
            if let Some(v) = s.at(frame_cycle) {
                want[*i] = v;
            }
        }
        let mut bits = self.driven;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if want[i].to_bits() == self.held[i].to_bits() {
                continue;
            }
            if task.tune(i, want[i]) {
                self.held[i] = want[i];
                self.changes += 1;
            } else {
                // A law given at run time without it (`simulate --controller`, `compare`'s).
                self.driven &= !(1 << i);
            }
        }
    }

    /// Changes the stimuli made so far.
    pub fn changes(&self) -> u64 {
        self.changes
    }

    /// Tunable `i` was set to `value` from outside: its value without the stimuli.
    #[inline]
    fn outside(&mut self, i: usize, value: f64) {
        self.base[i] = value;
        self.held[i] = value;
    }
}

/// The value `schedule`'s stimuli give tunable `i` for the frame of plant
/// cycle `frame_cycle`, where a window holds it (the last in file order):
/// what a session reports of a tunable a stimulus drives.
pub fn driven_value(schedule: &Schedule, i: usize, frame_cycle: u64) -> Option<f64> {
    schedule
        .stimuli
        .list
        .iter()
        .rev()
        .filter(|s| s.target == Target::Tunable(i))
        .find_map(|s| s.at(frame_cycle))
}

/// A law changed from outside the stimuli (a calibration, a session's
/// `set`), the stimuli told: what [`super::Tuner::poll`] and
/// [`super::apply_at`] are given where a schedule has tunable stimuli.
pub struct Outside<'a, T: Tunable> {
    /// The law.
    pub task: &'a mut T,
    /// The stimuli.
    pub stimuli: &'a mut TunableStimuli,
}

impl<T: Tunable> Tunable for Outside<'_, T> {
    #[inline]
    fn tune(&mut self, i: usize, value: f64) -> bool {
        let took = self.task.tune(i, value);
        if took {
            self.stimuli.outside(i, value);
        }
        took
    }
}

//! The plant's side of the command link: which damper command acts in each step.
//!
//! The plant takes up (latches) a command the moment it sees it, as a current
//! driver latches its set point, and applies the latched one from its next step.
//! A command that answers no frame the plant has sent is refused. At the start
//! of step k the frame of cycle k-1 was due an answer (if the controller
//! answers it: a controller N times slower answers every N-th); none is a
//! deadline miss and the last command is held. After `timeout` cycles without a
//! fresh command, or while the link reports bad frames, the plant applies the
//! passive current until fresh, clean commands return.

use skyloop_io::messages::CommandMsg;

use crate::decisions::command_tag;

/// What became of a command offered to the slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TakeUpOutcome {
    /// Latched: it acts from the next step.
    Taken,
    /// The command already latched, seen again.
    Repeated,
    /// It answers a frame the plant has not sent: refused.
    Unmatched,
}

/// A change of the plant's fail-safe state, for the run's events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlotEvent {
    /// No fresh command for this many cycles: passive current.
    Silent(u64),
    /// Fresh commands again: control resumed.
    Resumed,
    /// A command frame failed its link check: passive current.
    LinkFault,
    /// Command frames clean again.
    LinkClean,
}

/// What acts in one step, and what the choice found.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Applied {
    /// Damper currents (A).
    pub current_a: [f64; 4],
    /// The frame due an answer was not answered in time.
    pub deadline_miss: bool,
    /// The latched command, if any: the cycle it answers and its age (cycles).
    pub command: Option<(u64, u64)>,
    /// The latched command's fail-safe code (0: control active).
    pub controller_failsafe: u8,
    /// The plant's own fail-safe is engaged.
    pub plant_failsafe: bool,
    /// Up to two changes of the fail-safe state in this step.
    pub events: [Option<SlotEvent>; 2],
}

/// The plant's command slot.
#[derive(Debug, Clone)]
pub struct CommandSlot {
    latched: Option<CommandMsg>,
    fresh: bool,
    cycles_without: u64,
    failsafe: bool,
    bad_counted: u64,
    link_hold: u64,
    timeout_cycles: u64,
    recover_cycles: u64,
    ratio: u64,
    passive_current_a: f64,
}

impl CommandSlot {
    /// A slot for a controller answering every `ratio`-th frame, silent after
    /// `timeout_cycles` of its periods, link-clean after `recover_cycles` fresh commands.
    pub fn new(
        ratio: u64,
        timeout_cycles: u64,
        recover_cycles: u64,
        passive_current_a: f64,
    ) -> Self {
        CommandSlot {
            latched: None,
            fresh: false,
            cycles_without: 0,
            failsafe: false,
            bad_counted: 0,
            link_hold: 0,
            timeout_cycles: timeout_cycles.max(1) * ratio.max(1),
            recover_cycles: recover_cycles.max(1),
            ratio: ratio.max(1),
            passive_current_a,
        }
    }

    /// Offers a command that arrived after the plant sent frame `last_sent`.
    #[inline]
    pub fn take_up(&mut self, c: CommandMsg, last_sent: Option<u64>) -> TakeUpOutcome {
        if last_sent.is_none_or(|k| c.cycle > k) {
            return TakeUpOutcome::Unmatched;
        }
        if self
            .latched
            .is_some_and(|l| l.cycle == c.cycle && command_tag(&l) == command_tag(&c))
        {
            return TakeUpOutcome::Repeated;
        }
        self.latch(c);
        TakeUpOutcome::Taken
    }

    /// Latches `c` as it is: what [`CommandSlot::take_up`] does with a command
    /// it takes, and what a replay does with one its decisions say was taken.
    #[inline]
    pub fn latch(&mut self, c: CommandMsg) {
        self.latched = Some(c);
        self.fresh = true;
    }

    /// The latched command.
    #[inline]
    pub fn latched(&self) -> Option<&CommandMsg> {
        self.latched.as_ref()
    }

    /// The passive current everywhere, for the steps before any choice (step 0).
    pub fn passive(&self) -> Applied {
        Applied {
            current_a: [self.passive_current_a; 4],
            ..Applied::default()
        }
    }

    /// Chooses what acts in step `k >= 1`; `bad_frames` is the link's count of
    /// bad command frames so far.
    #[inline]
    pub fn select(&mut self, k: u64, bad_frames: u64) -> Applied {
        let mut out = self.passive();
        let due = (k - 1) % self.ratio == 0;
        let answered = self.latched.is_some_and(|c| c.cycle >= k - 1);
        let fresh = std::mem::replace(&mut self.fresh, false);
        self.cycles_without = if fresh { 0 } else { self.cycles_without + 1 };
        out.deadline_miss = due && !answered;
        let mut n = 0;
        let mut note = |e: SlotEvent| {
            out.events[n] = Some(e);
            n = (n + 1).min(1);
        };
        if bad_frames > self.bad_counted {
            self.bad_counted = bad_frames;
            if self.link_hold == 0 {
                note(SlotEvent::LinkFault);
            }
            self.link_hold = self.recover_cycles;
        } else if self.link_hold > 0 && fresh {
            self.link_hold -= 1;
            if self.link_hold == 0 {
                note(SlotEvent::LinkClean);
            }
        }
        let silent = self.cycles_without >= self.timeout_cycles || self.link_hold > 0;
        if silent && !self.failsafe {
            self.failsafe = true;
            if self.link_hold == 0 {
                note(SlotEvent::Silent(self.cycles_without));
            }
        } else if !silent && self.failsafe {
            self.failsafe = false;
            note(SlotEvent::Resumed);
        }
        if let Some(c) = self.latched {
            if !self.failsafe {
                out.current_a = c.current_cmd_a;
            }
            out.command = Some((c.cycle, k - 1 - c.cycle.min(k - 1)));
            out.controller_failsafe = c.failsafe;
        }
        out.plant_failsafe = self.failsafe;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(cycle: u64, current_a: f64) -> CommandMsg {
        CommandMsg {
            task_cycle: cycle,
            ..CommandMsg::new(cycle, [current_a; 4], 0)
        }
    }

    #[test]
    fn an_answer_in_time_acts_in_the_next_step() {
        let mut s = CommandSlot::new(1, 20, 20, 0.3);
        for k in 0..100u64 {
            assert_eq!(
                s.take_up(cmd(k, 1.0 + k as f64), Some(k)),
                TakeUpOutcome::Taken
            );
            let a = s.select(k + 1, 0);
            assert_eq!(a.current_a, [1.0 + k as f64; 4]);
            assert!(!a.deadline_miss && !a.plant_failsafe);
            assert_eq!(a.command, Some((k, 0)));
        }
    }

    #[test]
    fn a_missing_answer_is_a_miss_and_the_last_command_holds() {
        let mut s = CommandSlot::new(1, 20, 20, 0.3);
        s.take_up(cmd(0, 1.5), Some(0));
        assert!(!s.select(1, 0).deadline_miss);
        let a = s.select(2, 0);
        assert!(a.deadline_miss);
        assert_eq!(a.current_a, [1.5; 4]);
        assert_eq!(a.command, Some((0, 1)));
    }

    #[test]
    fn silence_engages_the_passive_current_after_the_timeout_and_fresh_commands_release_it() {
        let mut s = CommandSlot::new(1, 5, 20, 0.3);
        s.take_up(cmd(0, 1.5), Some(0));
        s.select(1, 0);
        let mut engaged_at = None;
        for k in 2..20 {
            let a = s.select(k, 0);
            if a.plant_failsafe && engaged_at.is_none() {
                engaged_at = Some(k);
                assert_eq!(a.events[0], Some(SlotEvent::Silent(5)));
                assert_eq!(a.current_a, [0.3; 4]);
            }
        }
        assert_eq!(engaged_at, Some(6));
        s.take_up(cmd(19, 1.0), Some(19));
        let a = s.select(20, 0);
        assert!(!a.plant_failsafe);
        assert_eq!(a.events[0], Some(SlotEvent::Resumed));
        assert_eq!(a.current_a, [1.0; 4]);
    }

    #[test]
    fn a_slower_controller_owes_every_nth_frame_only() {
        let mut s = CommandSlot::new(2, 20, 20, 0.3);
        s.take_up(cmd(0, 1.0), Some(0));
        assert!(!s.select(1, 0).deadline_miss, "frame 0 answered");
        assert!(!s.select(2, 0).deadline_miss, "frame 1 is not due");
        assert!(s.select(3, 0).deadline_miss, "frame 2 was due");
    }

    #[test]
    fn a_bad_frame_holds_the_passive_current_until_enough_clean_ones() {
        let mut s = CommandSlot::new(1, 20, 3, 0.3);
        s.take_up(cmd(0, 1.0), Some(0));
        let a = s.select(1, 1);
        assert!(a.plant_failsafe);
        assert_eq!(a.events[0], Some(SlotEvent::LinkFault));
        assert_eq!(a.current_a, [0.3; 4]);
        let mut released = None;
        for k in 1..10u64 {
            s.take_up(cmd(k, 1.0), Some(k));
            let a = s.select(k + 1, 1);
            if !a.plant_failsafe {
                released = Some(k + 1);
                assert_eq!(
                    a.events,
                    [Some(SlotEvent::LinkClean), Some(SlotEvent::Resumed)]
                );
                break;
            }
        }
        assert_eq!(released, Some(4));
    }

    #[test]
    fn commands_answering_unsent_frames_are_refused_and_repeats_are_not_fresh() {
        let mut s = CommandSlot::new(1, 20, 20, 0.3);
        assert_eq!(
            s.take_up(cmd(0, 1.0), None),
            TakeUpOutcome::Unmatched,
            "nothing sent yet"
        );
        assert_eq!(
            s.take_up(cmd(6, 1.0), Some(5)),
            TakeUpOutcome::Unmatched,
            "ahead of the plant"
        );
        assert_eq!(
            s.take_up(cmd(u64::MAX - 3, 2.0), Some(5)),
            TakeUpOutcome::Unmatched,
            "forged"
        );
        assert!(s.latched().is_none());
        assert_eq!(s.take_up(cmd(5, 1.0), Some(5)), TakeUpOutcome::Taken);
        assert_eq!(s.take_up(cmd(5, 1.0), Some(5)), TakeUpOutcome::Repeated);
        s.select(6, 0);
        assert_eq!(s.take_up(cmd(5, 1.0), Some(6)), TakeUpOutcome::Repeated);
        let a = s.select(7, 0);
        assert!(a.deadline_miss, "a repeat is no answer to frame 6");
    }
}

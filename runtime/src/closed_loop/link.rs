//! The link between the plant and the controller for sensor frames and
//! commands, as the two traits the loops are built from, and the link that is
//! a call in one process ([`InProcess`], `skyloop simulate`). The nodes
//! implement them over iceoryx2 shared memory and CAN (`crate::node::link`).

use skyloop_controller::estimator::Estimate;
use skyloop_controller::Controller;
use skyloop_fmu::FmuError;
use skyloop_io::messages::{CommandMsg, SensorMsg};

use super::controller_task::{command_msg, controller_input, ControllerTask};
use crate::calibrate::stimulus::{Outside, TunableStimuli};
use crate::calibrate::Tunable;

/// The plant's end: sends sensor frames, receives commands.
pub trait PlantLink {
    /// Sends sensor frame `cycle`.
    fn send_sensor(&mut self, cycle: u64, msg: &SensorMsg);
    /// The newest command that passed the link's checks, if one is waiting.
    fn poll_command(&mut self) -> Option<CommandMsg>;
    /// Command frames refused by the link's checks so far.
    fn bad_frames(&self) -> u64;
    /// In lockstep: whether all the controller will send for the last frame
    /// is in, `answered` saying whether the answer to it was taken up. On
    /// shared memory that answer is all; see `crate::node::link::LockstepCan` for CAN.
    fn lockstep_done(&mut self, answered: bool) -> bool {
        answered
    }
    /// Wakes a frame-triggered controller after a frame was sent.
    fn notify_frame(&self) {}
    /// Sleeps until a command may have come, or `until_ns`; where the link has
    /// no event to sleep on, one pause of a spin.
    fn wait_command(&self, _until_ns: u64) {
        std::hint::spin_loop();
    }
    /// Whether the controller wants the plant's true state with the next frame
    /// (`sensors.ideal`, in one process only).
    fn wants_truth(&self) -> bool {
        false
    }
    /// The plant's true state as the controller's estimate, before the frame goes out.
    fn take_truth(&mut self, _estimate: Estimate) {}
    /// Whether the link carries plant signals beyond the sensor frame (a
    /// device under test's bus that maps them).
    fn wants_signals(&self) -> bool {
        false
    }
    /// Every plant signal (`skyloop_fmu::SIGNALS`) after the cycle's step, before the frame goes out.
    fn take_signals(&mut self, _signals: &[f64; skyloop_fmu::SIGNAL_COUNT]) {}
    /// The XCP slave's number of the last change the link applied itself (a
    /// residual signal of an ECU's bus), 0 for none.
    fn residual_seq(&self) -> u32 {
        0
    }
    /// Whether the controller can answer no more (its law failed), in one process.
    fn peer_failed(&self) -> bool {
        false
    }
}

/// Who answers in one process: the run's own controller task, or one given
/// to it (training carries a controller from run to run). One per run.
#[allow(clippy::large_enum_variant)]
pub enum Answerer<'a> {
    /// None: the passive car.
    Nobody,
    /// The schedule's controller.
    Task(ControllerTask),
    /// A built-in controller carried between runs.
    Given(&'a mut Controller),
}

impl Tunable for Answerer<'_> {
    fn tune(&mut self, i: usize, value: f64) -> bool {
        match self {
            Answerer::Task(t) => t.tune(i, value),
            Answerer::Given(c) => c.tune(i, value),
            Answerer::Nobody => false,
        }
    }
}

/// The in-process link (`skyloop simulate`): a frame sent is answered at once
/// by the controller, on this thread, as the lockstep controller answers it
/// (every frame, its period index counting each), the schedule's tunable
/// stimuli applied before it as the controller node applies them, and the
/// command waits to be polled. It is the same loop as the nodes', with the
/// link cut to a call.
pub struct InProcess<'a> {
    answerer: Answerer<'a>,
    stimuli: TunableStimuli,
    ideal: bool,
    truth: Option<Estimate>,
    pending: Option<CommandMsg>,
    task_cycle: u64,
    /// The frame whose answer failed (an FMU's error), with the error.
    failed: Option<(u64, FmuError)>,
}

impl<'a> InProcess<'a> {
    /// A link to `answerer` under `schedule`: its tunable stimuli, and the
    /// true state fed where it says `sensors.ideal`.
    pub fn new(answerer: Answerer<'a>, schedule: &skyloop_schedule::Schedule) -> Self {
        InProcess {
            answerer,
            stimuli: TunableStimuli::new(schedule),
            ideal: schedule.ideal_sensors,
            truth: None,
            pending: None,
            task_cycle: 0,
            failed: None,
        }
    }

    /// The frame and the error of a failed answer, if one failed.
    pub fn failure(&self) -> Option<&(u64, FmuError)> {
        self.failed.as_ref()
    }

    /// Sets tunable `i` of the controller before the next frame it answers;
    /// false where its law has no such parameter.
    pub fn tune(&mut self, i: usize, value: f64) -> bool {
        Outside {
            task: &mut self.answerer,
            stimuli: &mut self.stimuli,
        }
        .tune(i, value)
    }

    /// Ends the link, handing back the controller task.
    pub fn finish(self) -> Option<ControllerTask> {
        match self.answerer {
            Answerer::Task(t) => Some(t),
            Answerer::Given(_) | Answerer::Nobody => None,
        }
    }
}

impl PlantLink for InProcess<'_> {
    #[inline]
    fn send_sensor(&mut self, cycle: u64, msg: &SensorMsg) {
        if self.failed.is_some() {
            return;
        }
        let input = controller_input(msg.frame(), msg.alive_counter, true, true);
        self.stimuli.apply(&mut self.answerer, msg.cycle);
        let truth = self.truth.take().filter(|_| self.ideal);
        let cmd = match (&mut self.answerer, truth) {
            (Answerer::Nobody, _) => return,
            (Answerer::Task(t), Some(e)) => t.process_ideal(&e),
            (Answerer::Task(t), None) => t.process(&input),
            (Answerer::Given(c), Some(e)) => c.step_ideal(&e),
            (Answerer::Given(c), None) => c.step(&input),
        };
        if let Answerer::Task(t) = &self.answerer {
            if let Some(e) = t.fault() {
                self.failed = Some((cycle, e.clone()));
                return;
            }
        }
        self.pending = Some(command_msg(&cmd, msg, self.task_cycle));
        self.task_cycle += 1;
    }

    #[inline]
    fn poll_command(&mut self) -> Option<CommandMsg> {
        self.pending.take()
    }

    fn bad_frames(&self) -> u64 {
        0
    }

    #[inline]
    fn lockstep_done(&mut self, answered: bool) -> bool {
        answered || self.failed.is_some()
    }

    fn wants_truth(&self) -> bool {
        self.ideal
    }

    fn take_truth(&mut self, estimate: Estimate) {
        self.truth = Some(estimate);
    }

    fn peer_failed(&self) -> bool {
        self.failed.is_some()
    }
}

/// The controller's end: receives sensor frames, sends commands.
pub trait ControllerLink {
    /// The newest sensor frame waiting, with whether it passed the link's checks.
    fn poll_sensor(&mut self) -> Option<(SensorMsg, bool)>;
    /// Sends a command; false when the transport refused it.
    fn send_command(&mut self, msg: &CommandMsg) -> bool;
    /// Sleeps until a frame may have come, or `timeout_ns` passes (one spin
    /// pause where the link has no event to sleep on).
    fn wait_sensor(&self, _timeout_ns: u64) {
        std::hint::spin_loop();
    }
    /// Wakes the plant after a command was sent to a frame-triggered loop.
    fn notify_command(&self) {}
    /// The E2E counter the next command will carry on the wire (0 where there is none).
    fn next_wire_counter(&self) -> u8 {
        0
    }
    /// Whole frames assembled so far, where the link assembles them (CAN).
    fn arrivals(&self) -> u64 {
        0
    }
    /// Sensor messages the receiving socket dropped so far, as the kernel
    /// counts them (CAN; 0 where nothing is dropped or the kernel does not say).
    fn dropped(&self) -> u64 {
        0
    }
    /// After each frame dealt with (lockstep over CAN: says so to the plant).
    fn done_with_frame(&mut self) {}
}

//! The nodes' links, the traits of [`crate::closed_loop::link`] over the
//! transports: iceoryx2 shared memory, and CAN (see [`super::bus`]), each
//! alone in real time and with the lockstep progress beside it.

use skyloop_io::messages::{CommandMsg, LockstepMsg, SensorMsg};
use std::time::Duration;

use skyloop_io::shm::{latest, notify, send, wait, ControllerPorts, PlantPorts, Pub, Sub};

use super::bus::{ControllerCan, FromBus, PlantCan};
use crate::alloc_count::in_transport;
use crate::can_wire::sensor_frame;
use crate::closed_loop::link::{ControllerLink, PlantLink};

/// The plant's end on shared memory.
pub struct ShmPlant<'a>(pub &'a PlantPorts);

impl PlantLink for ShmPlant<'_> {
    #[inline]
    fn send_sensor(&mut self, _cycle: u64, msg: &SensorMsg) {
        let _ = in_transport(|| send(&self.0.sensor, *msg));
    }

    #[inline]
    fn poll_command(&mut self) -> Option<CommandMsg> {
        in_transport(|| latest(&self.0.command))
    }

    fn bad_frames(&self) -> u64 {
        0
    }

    #[inline]
    fn notify_frame(&self) {
        in_transport(|| notify(&self.0.sensor_ready));
    }

    #[inline]
    fn wait_command(&self, until_ns: u64) {
        let left = until_ns.saturating_sub(crate::rt::now_ns());
        if left > 0 {
            in_transport(|| wait(&self.0.command_ready, Duration::from_nanos(left)));
        }
    }
}

impl PlantLink for PlantCan {
    #[inline]
    fn send_sensor(&mut self, cycle: u64, msg: &SensorMsg) {
        PlantCan::send_sensor(self, cycle, msg)
    }

    #[inline]
    fn poll_command(&mut self) -> Option<CommandMsg> {
        let mut newest = None;
        while let Some(f) = in_transport(|| self.poll()) {
            if let FromBus::Command(c) = f {
                newest = Some(c);
            }
        }
        newest
    }

    #[inline]
    fn bad_frames(&self) -> u64 {
        PlantCan::bad_frames(self)
    }
}

/// The plant's end of the CAN link in lockstep: the bus, and the controller's
/// progress on shared memory ([`LockstepMsg`]). A frame is done with once the
/// controller has assembled every frame the plant sent whole and every command
/// message it put on the bus since has come in, whatever those say (the E2E
/// checks and the slot judge them at the next step): a frame the faults drop
/// is waited for not at all, a duplicated answer twice, a corrupt one once.
pub struct LockstepCan<'a> {
    /// The bus.
    pub bus: &'a mut PlantCan,
    /// The controller's progress.
    pub progress: &'a Sub<LockstepMsg>,
    /// The newest progress seen.
    pub seen: LockstepMsg,
}

impl PlantLink for LockstepCan<'_> {
    #[inline]
    fn send_sensor(&mut self, cycle: u64, msg: &SensorMsg) {
        PlantLink::send_sensor(self.bus, cycle, msg)
    }

    #[inline]
    fn poll_command(&mut self) -> Option<CommandMsg> {
        PlantLink::poll_command(self.bus)
    }

    fn bad_frames(&self) -> u64 {
        self.bus.bad_frames()
    }

    #[inline]
    fn lockstep_done(&mut self, _answered: bool) -> bool {
        if let Some(p) = in_transport(|| latest(self.progress)) {
            self.seen = p;
        }
        self.seen.arrivals >= self.bus.delivered()
            && self.bus.frames_in() >= self.seen.messages_sent
    }
}

/// The controller's end on shared memory.
pub struct ShmController<'a>(pub &'a ControllerPorts);

impl ControllerLink for ShmController<'_> {
    #[inline]
    fn poll_sensor(&mut self) -> Option<(SensorMsg, bool)> {
        in_transport(|| latest(&self.0.sensor)).map(|m| (m, true))
    }

    #[inline]
    fn send_command(&mut self, msg: &CommandMsg) -> bool {
        in_transport(|| send(&self.0.command, *msg)).is_ok()
    }

    #[inline]
    fn wait_sensor(&self, timeout_ns: u64) {
        in_transport(|| wait(&self.0.sensor_ready, Duration::from_nanos(timeout_ns)));
    }

    #[inline]
    fn notify_command(&self) {
        in_transport(|| notify(&self.0.command_ready));
    }
}

impl ControllerLink for ControllerCan {
    #[inline]
    fn poll_sensor(&mut self) -> Option<(SensorMsg, bool)> {
        in_transport(|| self.poll()).map(|f| {
            (
                SensorMsg {
                    alive_counter: f.counter,
                    ..SensorMsg::of(f.cycle, &sensor_frame(&f))
                },
                f.link_ok,
            )
        })
    }

    #[inline]
    fn send_command(&mut self, msg: &CommandMsg) -> bool {
        self.send(msg.cycle, &msg.current_cmd_a, msg.failsafe);
        true
    }

    fn next_wire_counter(&self) -> u8 {
        self.next_counter()
    }

    fn arrivals(&self) -> u64 {
        self.arrivals
    }

    fn dropped(&self) -> u64 {
        ControllerCan::dropped(self)
    }
}

/// The controller's end of the CAN link in lockstep: the bus, and its
/// progress said on shared memory after each frame (see [`LockstepCan`]).
pub struct LockstepCanController<'a> {
    /// The bus.
    pub bus: &'a mut ControllerCan,
    /// Where it says its progress.
    pub progress: &'a Pub<LockstepMsg>,
}

impl ControllerLink for LockstepCanController<'_> {
    #[inline]
    fn poll_sensor(&mut self) -> Option<(SensorMsg, bool)> {
        ControllerLink::poll_sensor(self.bus)
    }

    #[inline]
    fn send_command(&mut self, msg: &CommandMsg) -> bool {
        ControllerLink::send_command(self.bus, msg)
    }

    fn next_wire_counter(&self) -> u8 {
        self.bus.next_counter()
    }

    fn arrivals(&self) -> u64 {
        self.bus.arrivals
    }

    fn dropped(&self) -> u64 {
        self.bus.dropped()
    }

    #[inline]
    fn done_with_frame(&mut self) {
        let msg = LockstepMsg {
            arrivals: self.bus.arrivals,
            messages_sent: self.bus.messages_sent,
        };
        let _ = in_transport(|| send(self.progress, msg));
    }
}

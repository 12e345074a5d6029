//! Time as the loops read it. A loop is handed its clock, as every task is
//! handed its time, and reads nothing else: the monotonic clock in the nodes,
//! a hand-moved one in tests of the loops without processes.

use std::cell::Cell;

/// Where a loop reads the time and waits for it (ns on one time base).
pub trait Clock {
    /// Now.
    fn now_ns(&self) -> u64;
    /// Sleeps until `t_ns` (an absolute wake-up).
    fn sleep_until(&self, t_ns: u64);
    /// Busy-waits until `t_ns` (an injected delay, which must hold the CPU).
    fn spin_until(&self, t_ns: u64);
}

impl<T: Clock + ?Sized> Clock for &T {
    #[inline]
    fn now_ns(&self) -> u64 {
        (**self).now_ns()
    }
    #[inline]
    fn sleep_until(&self, t_ns: u64) {
        (**self).sleep_until(t_ns)
    }
    #[inline]
    fn spin_until(&self, t_ns: u64) {
        (**self).spin_until(t_ns)
    }
}

/// `CLOCK_MONOTONIC`, through [`crate::rt`]: the nodes' clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct Monotonic;

impl Clock for Monotonic {
    #[inline]
    fn now_ns(&self) -> u64 {
        crate::rt::now_ns()
    }
    #[inline]
    fn sleep_until(&self, t_ns: u64) {
        crate::rt::sleep_until(t_ns)
    }
    #[inline]
    fn spin_until(&self, t_ns: u64) {
        crate::rt::spin_until(t_ns)
    }
}

/// A clock that moves only when it is waited on or [`ManualClock::advance`]d:
/// a wait until a time in the past returns at once, one in the future jumps
/// there. For tests of the loops' timing on no machine's clock.
#[derive(Debug, Default)]
pub struct ManualClock {
    now_ns: Cell<u64>,
}

impl ManualClock {
    /// A clock that reads `start_ns`.
    pub fn new(start_ns: u64) -> Self {
        ManualClock {
            now_ns: Cell::new(start_ns),
        }
    }

    /// Moves the clock on by `ns`.
    pub fn advance(&self, ns: u64) {
        self.now_ns.set(self.now_ns.get() + ns);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.now_ns.get()
    }
    fn sleep_until(&self, t_ns: u64) {
        self.now_ns.set(self.now_ns.get().max(t_ns));
    }
    fn spin_until(&self, t_ns: u64) {
        self.sleep_until(t_ns)
    }
}

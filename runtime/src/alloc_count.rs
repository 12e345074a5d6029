//! A counting global allocator: it counts allocations made on a thread while
//! that thread has asked to be watched, so a node can prove that its real-time
//! loop allocates nothing after start.
//!
//! Allocations made inside the transport (wrapped in [`in_transport`]) are
//! counted apart: iceoryx2 0.10 allocates one small shared-state block per loaned
//! sample and some bookkeeping when a new peer connects, which skyloop's own code
//! cannot avoid; summaries report both counts.
//!
//! With `SKYLOOP_ALLOC_TRACE` set, the first three counted allocations of a
//! watched thread print a backtrace, to find where they come from.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The allocator; install it with `#[global_allocator]`.
pub struct CountingAlloc;

thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
    static IN_TRANSPORT: Cell<bool> = const { Cell::new(false) };
    static TRANSPORT_COUNT: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded to the system allocator unchanged.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[inline]
fn note() {
    // try_with: the thread-locals may be gone while a thread exits.
    let _ = WATCHING.try_with(|w| {
        if w.get() {
            if IN_TRANSPORT.try_with(|t| t.get()).unwrap_or(false) {
                let _ = TRANSPORT_COUNT.try_with(|c| c.set(c.get() + 1));
                return;
            }
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
            if TRACE.load(std::sync::atomic::Ordering::Relaxed) && COUNT.with(|c| c.get()) <= 3 {
                w.set(false);
                eprintln!("ALLOC {}", std::backtrace::Backtrace::force_capture());
                w.set(true);
            }
        }
    });
}

static TRACE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Starts counting this thread's allocations from zero.
pub fn watch() {
    TRANSPORT_COUNT.with(|c| c.set(0));
    TRACE.store(
        std::env::var_os("SKYLOOP_ALLOC_TRACE").is_some(),
        std::sync::atomic::Ordering::Relaxed,
    );
    COUNT.with(|c| c.set(0));
    WATCHING.with(|w| w.set(true));
}

/// Stops counting and returns the counts since [`watch`]: skyloop's own, and the transport's.
pub fn unwatch() -> (u64, u64) {
    WATCHING.with(|w| w.set(false));
    (COUNT.with(|c| c.get()), TRANSPORT_COUNT.with(|c| c.get()))
}

/// Runs `f` (a call into the transport), counting its allocations apart.
#[inline]
pub fn in_transport<R>(f: impl FnOnce() -> R) -> R {
    IN_TRANSPORT.with(|t| t.set(true));
    let r = f();
    IN_TRANSPORT.with(|t| t.set(false));
    r
}

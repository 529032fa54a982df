//! SIGINT, SIGTERM, SIGHUP and SIGUSR1 (a batch system's warning before a time limit): the
//! handler only records the signal; the front ends poll it, stop the solver at a step boundary,
//! write a snapshot and the results, and exit with 128 + the signal (130, 143, 129, 138).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

pub use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM, SIGUSR1};

/// The last signal received (0: none), shared with the handlers.
static PENDING: OnceLock<Arc<AtomicUsize>> = OnceLock::new();

fn pending_flag() -> &'static Arc<AtomicUsize> {
    PENDING.get_or_init(|| {
        let flag = Arc::new(AtomicUsize::new(0));
        for sig in [SIGINT, SIGTERM, SIGHUP, SIGUSR1] {
            // A signal that cannot be caught keeps its default action (the run still ends).
            let _ = signal_hook::flag::register_usize(sig, flag.clone(), sig as usize);
        }
        flag
    })
}

/// Set by [`keep_pending`]: a signal received before a run starts stops that run too.
static KEEP: AtomicBool = AtomicBool::new(false);

/// Installs the handlers (once per process) and forgets any signal received before, unless
/// [`keep_pending`] was called.
pub fn install() {
    let flag = pending_flag();
    if !KEEP.load(Ordering::SeqCst) {
        flag.store(0, Ordering::SeqCst);
    }
}

/// Installs the handlers now and keeps a signal for the runs that follow: a process that runs
/// several runs (a study task) stops at the first one after the signal.
pub fn keep_pending() {
    KEEP.store(true, Ordering::SeqCst);
    pending_flag();
}

/// The signal received since [`install`], if any.
pub fn pending() -> Option<i32> {
    match pending_flag().load(Ordering::SeqCst) {
        0 => None,
        s => Some(s as i32),
    }
}

/// Records `sig` as if it had been received (the TUI does so when its terminal goes away).
pub fn raise_soft(sig: i32) {
    pending_flag().store(sig as usize, Ordering::SeqCst);
}

/// The signal's name, for messages.
pub fn name(sig: i32) -> &'static str {
    match sig {
        SIGINT => "Ctrl-C (SIGINT)",
        SIGTERM => "SIGTERM",
        SIGHUP => "a hang-up (SIGHUP)",
        SIGUSR1 => "SIGUSR1 (the batch system's warning before a time limit)",
        _ => "a signal",
    }
}

/// A rank other than 0 of a distributed run: the signals are caught and left to rank 0, which
/// stops the run at a step boundary and ends the other ranks itself.
pub fn leave_to_rank_0() {
    pending_flag();
}

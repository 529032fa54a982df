//! SIGINT, SIGTERM and SIGHUP: the handler only records the signal; the front ends poll it,
//! stop the solver at a step boundary, write a snapshot and the results, and exit with
//! 128 + the signal (130, 143, 129).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

pub use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// The last signal received (0: none), shared with the handlers.
static PENDING: OnceLock<Arc<AtomicUsize>> = OnceLock::new();

fn pending_flag() -> &'static Arc<AtomicUsize> {
    PENDING.get_or_init(|| {
        let flag = Arc::new(AtomicUsize::new(0));
        for sig in [SIGINT, SIGTERM, SIGHUP] {
            // A signal that cannot be caught keeps its default action (the run still ends).
            let _ = signal_hook::flag::register_usize(sig, flag.clone(), sig as usize);
        }
        flag
    })
}

/// Installs the handlers (once per process) and forgets any signal received before.
pub fn install() {
    pending_flag().store(0, Ordering::SeqCst);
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
        _ => "a signal",
    }
}

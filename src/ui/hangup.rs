//! Notices the terminal going away. The terminal's reader (crossterm) reads a hung-up terminal
//! in a loop that only a "would block" ends (end-of-file and other errors repeat forever), so
//! a watch thread polls standard input for a hang-up instead. On one it records SIGHUP and
//! puts an empty non-blocking pipe in place of standard input: the reader's next read would
//! block, it returns, and the event loop ends the session as a hang-up (snapshot, results,
//! exit 129). Standard output and error go to `/dev/null` from then on: writes to the dead
//! terminal fail, and the terminal library's clean-up reports such failures by panicking.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use crate::headless::signals;

/// The running watch; [`Watch::stop`] ends it.
pub struct Watch {
    done: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Watch {
    /// Starts watching standard input.
    pub fn start() -> Watch {
        let done = Arc::new(AtomicBool::new(false));
        let d = done.clone();
        let thread = std::thread::Builder::new()
            .name("hangup".into())
            .spawn(move || watch(&d))
            .ok();
        Watch { done, thread }
    }

    /// Stops the watch thread.
    pub fn stop(mut self) {
        self.done.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn watch(done: &AtomicBool) {
    while !done.load(Ordering::SeqCst) {
        let mut fd = libc::pollfd {
            fd: 0,
            events: 0,
            revents: 0,
        };
        // SAFETY: poll(2) on one initialised pollfd, 100 ms at most.
        let n = unsafe { libc::poll(&mut fd, 1, 100) };
        if n > 0 && fd.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
            signals::raise_soft(signals::SIGHUP);
            let mut ends = [0; 2];
            // SAFETY: pipe2(2) into a two-element array, dup2(2) of its read end onto
            // standard input and close(2) of that end; the write end stays open to the end of
            // the process, so the pipe reads "would block", never end-of-file. Then open(2) of
            // a constant C string, dup2(2) onto standard output and error, close(2).
            unsafe {
                if libc::pipe2(ends.as_mut_ptr(), libc::O_NONBLOCK | libc::O_CLOEXEC) == 0 {
                    libc::dup2(ends[0], 0);
                    libc::close(ends[0]);
                }
                let null = libc::open(c"/dev/null".as_ptr(), libc::O_WRONLY | libc::O_CLOEXEC);
                if null >= 0 {
                    libc::dup2(null, 1);
                    libc::dup2(null, 2);
                    libc::close(null);
                }
            }
            return;
        }
    }
}

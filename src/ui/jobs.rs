//! Slow work handed to a thread of its own so that the screen keeps redrawing and `q` keeps
//! working: building (packing) a world, and writing the results of an ended run. The event
//! loop polls a job every tick; a job left behind on quitting ends with the process.

use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::thread::JoinHandle;
use std::time::Instant;

/// A piece of work running in its own thread.
pub struct Job<T> {
    rx: Receiver<T>,
    thread: Option<JoinHandle<()>>,
    /// When it started.
    pub started: Instant,
    /// What it does, for the message line ("packing the cells").
    pub label: String,
}

impl<T: Send + 'static> Job<T> {
    /// Starts `work` in a thread named `name`.
    pub fn spawn(
        name: &str,
        label: impl Into<String>,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Result<Job<T>, String> {
        let (tx, rx) = channel();
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                let _ = tx.send(work());
            })
            .map_err(|e| format!("cannot start a thread for {name}: {e}"))?;
        Ok(Job {
            rx,
            thread: Some(thread),
            started: Instant::now(),
            label: label.into(),
        })
    }

    /// The result once the work is done. A job whose thread panicked re-raises the panic
    /// here, where the terminal's panic hook restores the screen.
    pub fn poll(&mut self) -> Option<T> {
        match self.rx.try_recv() {
            Ok(v) => Some(v),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                if let Some(Err(p)) = self.thread.take().map(JoinHandle::join) {
                    std::panic::resume_unwind(p);
                }
                None
            }
        }
    }

    /// Waits for the result (on the way out, where the results must be on disk).
    pub fn wait(mut self) -> Option<T> {
        let v = self.rx.recv().ok();
        if let Some(Err(p)) = self.thread.take().map(JoinHandle::join) {
            std::panic::resume_unwind(p);
        }
        v
    }

    /// Whole seconds since it started.
    pub fn seconds(&self) -> u64 {
        self.started.elapsed().as_secs()
    }
}

//! Work on the mesh handed to a worker thread, whose result copies of a session made
//! meanwhile share (compare mode clones sessions): each holder settles it into its own
//! document.

use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

/// A worker's result, shared by clones (see the module docs).
#[derive(Debug)]
pub(crate) struct Job<T>(Arc<Mutex<State<T>>>);

impl<T> Clone for Job<T> {
    fn clone(&self) -> Self {
        Self(Arc::clone(&self.0))
    }
}

#[derive(Debug)]
enum State<T> {
    Running(JoinHandle<T>),
    Done(T),
    Taken,
}

impl<T: Clone + Send + 'static> Job<T> {
    /// Runs `work(input)` on a thread named `name`; hands `input` back where no thread could
    /// be started (nothing is lost with it: the caller runs the work itself).
    pub fn spawn<I: Send + 'static>(name: &str, input: I, work: fn(I) -> T) -> Result<Self, I> {
        let slot = Arc::new(Mutex::new(Some(input)));
        let held = Arc::clone(&slot);
        let spawned = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                // the slot is emptied by the caller only if this thread never started
                let input = held.lock().unwrap_or_else(PoisonError::into_inner).take();
                work(input.expect("a started worker finds its input"))
            });
        match spawned {
            Ok(worker) => Ok(Self(Arc::new(Mutex::new(State::Running(worker))))),
            Err(_) => {
                let input = slot.lock().unwrap_or_else(PoisonError::into_inner).take();
                Err(input.expect("a thread that never started left its input"))
            }
        }
    }

    /// Whether the result is ready (waiting for it would not block).
    pub fn is_finished(&self) -> bool {
        match &*self.0.lock().unwrap_or_else(PoisonError::into_inner) {
            State::Running(worker) => worker.is_finished(),
            State::Done(_) | State::Taken => true,
        }
    }

    /// Waits for the result; a copy stays for the other holders, if any.
    pub fn wait(self) -> T {
        let mut state = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let result = match std::mem::replace(&mut *state, State::Taken) {
            // the work catches its own panics and hands the sets back; one that still got
            // out is a bug, raised here as it would have been without the worker
            State::Running(worker) => worker
                .join()
                .unwrap_or_else(|p| std::panic::resume_unwind(p)),
            State::Done(result) => result,
            State::Taken => unreachable!("the last holder takes the result"),
        };
        if Arc::strong_count(&self.0) > 1 {
            *state = State::Done(result.clone());
        }
        result
    }
}

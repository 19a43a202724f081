//! A background thread that runs until it is told to stop (the serial link's reader, the
//! rosbridge client, the fake radio): the flag it polls, and the join when its owner stops
//! it or is dropped, so no such thread outlives what started it.

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

/// A thread that polls its stop flag; stopped and joined on [`StoppableThread::stop`] or drop.
/// Declared as its owner's first field, it is joined before the owner's other fields (its
/// channels, say) are dropped.
pub(crate) struct StoppableThread<T> {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<T>>,
}

impl<T: Send + 'static> StoppableThread<T> {
    /// Runs `body` on a thread named `name`; `body` polls `stop` (a clone of it) and returns
    /// soon after it is set.
    pub(crate) fn spawn(
        name: &str,
        stop: Arc<AtomicBool>,
        body: impl FnOnce() -> T + Send + 'static,
    ) -> io::Result<StoppableThread<T>> {
        let thread = std::thread::Builder::new().name(name.into()).spawn(body)?;
        Ok(StoppableThread {
            stop,
            thread: Some(thread),
        })
    }
}

impl<T> StoppableThread<T> {
    /// Whether the thread was told to stop.
    pub(crate) fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Tells the thread to stop and waits for it: what it returned, `None` once it was
    /// joined before or if it panicked.
    pub(crate) fn stop(&mut self) -> Option<T> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().and_then(|t| t.join().ok())
    }
}

impl<T> Drop for StoppableThread<T> {
    fn drop(&mut self) {
        self.stop();
    }
}

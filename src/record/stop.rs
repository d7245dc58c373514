//! A request to stop, from a signal: the CLI's SIGINT and SIGTERM handlers store the signal's
//! number here (`cli::signals`), and the long loops of the IO shell (recording, exporting,
//! training, a grid's units) poll it between messages or episodes and end cleanly: their
//! temporary files removed, what was complete kept. The core never sees it; nothing is stored
//! unless a handler is installed, so the library's callers (tests, Python) are unaffected.

use std::sync::atomic::{AtomicUsize, Ordering};

static SIGNAL: AtomicUsize = AtomicUsize::new(0);

/// The cell a signal handler stores the signal's number into.
pub fn cell() -> &'static AtomicUsize {
    &SIGNAL
}

/// The signal that asked to stop, if one has.
#[inline]
pub fn requested() -> Option<i32> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s as i32),
    }
}

/// `Err` once a signal has asked to stop.
#[inline]
pub fn check() -> Result<(), Interrupted> {
    match requested() {
        None => Ok(()),
        Some(signal) => Err(Interrupted { signal }),
    }
}

/// Stopped by a signal before the work was complete; the exit status is 128 + the signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "interrupted by {} before the work was complete: nothing was written under its name",
    signal_name(*.signal)
)]
pub struct Interrupted {
    pub signal: i32,
}

/// `SIGINT`, `SIGTERM`, or the number.
pub fn signal_name(signal: i32) -> String {
    match signal {
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        1 => "SIGHUP".into(),
        s => format!("signal {s}"),
    }
}

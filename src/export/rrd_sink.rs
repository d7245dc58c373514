//! The `.rrd` file writer of every export: the SDK's encoder on a writer thread, as the SDK's
//! own `FileSink` runs it (the same encoder, options and version, so the same bytes), but
//! writing into the export's [`AtomicFile`] through its [`Out`] and handing the file back.
//!
//! Why not the SDK's `FileSink`: it opens the file by its path, logs a write error and stops
//! (the caller sees only "File-writer thread shut down prematurely"), and writes the stream's
//! end (the footer) when dropped, where a failure is only logged. Here every error, the
//! footer's included, comes back as the OS's error with the file's name, and the export then
//! syncs and renames the file itself (or removes it).

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use rerun::external::re_log_encoding::{EncodeError, Encoder, EncodingOptions};
use rerun::log::LogMsg;
use rerun::sink::{LogSink, SinkFlushError};

use super::ExportError;
use crate::record::AtomicFile;
use crate::record::fault::Out;

enum Cmd {
    Send(Box<LogMsg>),
    Flush(SyncSender<Result<(), String>>),
}

/// What the writer thread left: the finished file, or the first error.
type Outcome = Option<Result<Out, std::io::Error>>;

/// The handle the export keeps: after the stream (and with it the sink) is dropped,
/// [`RrdFile::finish`] takes the finished file.
pub(crate) struct RrdFile {
    outcome: Arc<Mutex<Outcome>>,
}

/// The sink given to the SDK.
struct RrdSink {
    tx: Mutex<Option<SyncSender<Cmd>>>,
    thread: Mutex<Option<JoinHandle<()>>>,
    outcome: Arc<Mutex<Outcome>>,
}

/// A sink writing into `atomic`'s file, with the footer unless `footer` is false (see
/// [`super::rrd::file_sink`]), and the handle to take the file back with.
pub(crate) fn sink(
    atomic: &mut AtomicFile,
    footer: bool,
) -> Result<(Box<dyn LogSink>, RrdFile), ExportError> {
    let out = atomic.take();
    let version = rerun::build_info().version;
    let mut encoder = Encoder::new_eager(version, EncodingOptions::PROTOBUF_COMPRESSED, out)
        .map_err(|e| write_error(atomic, e))?;
    if !footer {
        encoder.do_not_emit_footer();
    }
    let outcome: Arc<Mutex<Outcome>> = Arc::new(Mutex::new(None));
    // Chunks the logging may be ahead of the encoder by. With the recording decoded on a thread
    // of its own, the logging outruns this thread, and at 1024 the queue held some 3 MB more at
    // 1000 episodes than at 100 (a 1.20x peak); at 64 it is 1.16x, as fast.
    let (tx, rx) = sync_channel(64);
    let slot = Arc::clone(&outcome);
    let thread = std::thread::Builder::new()
        .name("uwhunt-rrd-writer".into())
        .spawn(move || write_stream(encoder, &rx, &slot))
        .map_err(|e| ExportError::Rerun(format!("cannot start the writer thread: {e}")))?;
    let sink = RrdSink {
        tx: Mutex::new(Some(tx)),
        thread: Mutex::new(Some(thread)),
        outcome: Arc::clone(&outcome),
    };
    Ok((Box::new(sink), RrdFile { outcome }))
}

fn write_error(atomic: &AtomicFile, e: EncodeError) -> ExportError {
    crate::record::IoError::at("cannot write", atomic.target())(io_error(e)).into()
}

fn io_error(e: EncodeError) -> std::io::Error {
    match e {
        EncodeError::Write(e) => e,
        e => std::io::Error::other(e.to_string()),
    }
}

/// The writer thread: every message encoded in order; at the end (the channel closed: the
/// stream dropped) the stream's end written and the file handed back.
fn write_stream(mut encoder: Encoder<Out>, rx: &Receiver<Cmd>, slot: &Mutex<Outcome>) {
    let fail = |e: EncodeError| {
        *slot.lock().expect("the slot is never poisoned") = Some(Err(io_error(e)));
    };
    while let Ok(cmd) = rx.recv() {
        match cmd {
            Cmd::Send(msg) => {
                if let Err(e) = encoder.append(&msg) {
                    return fail(e);
                }
            }
            Cmd::Flush(done) => match encoder.flush_blocking() {
                Ok(()) => {
                    let _ = done.send(Ok(()));
                }
                Err(e) => {
                    // The outcome first, so the caller finds the cause when it hears.
                    let why = e.to_string();
                    fail(e);
                    let _ = done.send(Err(why));
                    return;
                }
            },
        }
    }
    match encoder.finish().and_then(|()| encoder.into_inner()) {
        Ok(out) => *slot.lock().expect("the slot is never poisoned") = Some(Ok(out)),
        Err(e) => fail(e),
    }
}

impl RrdFile {
    /// After the stream is dropped: syncs the finished file and renames it to its name.
    pub(crate) fn commit(self, atomic: AtomicFile) -> Result<(), ExportError> {
        let target = atomic.target().to_path_buf();
        match self.take() {
            Some(Ok(out)) => Ok(atomic
                .commit_file(out)
                .map_err(crate::record::IoError::at("cannot finish", &target))?),
            Some(Err(e)) => Err(crate::record::IoError::at("cannot write", &target)(e).into()),
            None => Err(ExportError::Rerun(
                "the stream was not closed before its file was committed".into(),
            )),
        }
    }

    /// `e` (an SDK error), or the writer's own error with the file's name when the writer
    /// failed (the cause of the SDK's error).
    pub(crate) fn explain(&self, atomic: &AtomicFile, e: ExportError) -> ExportError {
        match self.take() {
            Some(Err(io)) => crate::record::IoError::at("cannot write", atomic.target())(io).into(),
            _ => e,
        }
    }

    fn take(&self) -> Outcome {
        self.outcome
            .lock()
            .expect("the slot is never poisoned")
            .take()
    }
}

impl LogSink for RrdSink {
    fn send(&self, msg: LogMsg) {
        if let Some(tx) = &*self.tx.lock().expect("never poisoned") {
            // A writer that failed has said why in the outcome; the export reports it.
            let _ = tx.send(Cmd::Send(Box::new(msg)));
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        let (done, wait) = sync_channel(1);
        let sent = match &*self.tx.lock().expect("never poisoned") {
            Some(tx) => tx.send(Cmd::Flush(done)).is_ok(),
            None => false,
        };
        let failed = || {
            let why = match &*self.outcome.lock().expect("never poisoned") {
                Some(Err(e)) => e.to_string(),
                _ => "the writer thread has stopped".into(),
            };
            SinkFlushError::failed(why)
        };
        if !sent {
            return Err(failed());
        }
        match wait.recv_timeout(timeout) {
            Ok(r) => r.map_err(SinkFlushError::failed),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Err(SinkFlushError::Timeout),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => Err(failed()),
        }
    }

    fn defers_finalization_to_shutdown(&self) -> bool {
        true
    }
}

impl Drop for RrdSink {
    fn drop(&mut self) {
        // Closing the channel ends the stream; the thread writes its end and hands the file
        // back before the join returns.
        self.tx.lock().expect("never poisoned").take();
        if let Some(t) = self.thread.lock().expect("never poisoned").take() {
            let _ = t.join();
        }
    }
}

/// Ends an export whose stream the caller has dropped (so the writer has closed the file):
/// `result` is the logging's, `flushed` the stream's last flush; the file is committed when
/// both are fine, and an error is named by the writer's own error when the writer failed.
pub(crate) fn close<T>(
    result: Result<T, ExportError>,
    flushed: Result<(), impl std::fmt::Display>,
    file: RrdFile,
    atomic: AtomicFile,
) -> Result<T, ExportError> {
    let value = result.map_err(|e| file.explain(&atomic, e))?;
    flushed.map_err(|e| file.explain(&atomic, ExportError::Rerun(e.to_string())))?;
    file.commit(atomic)?;
    Ok(value)
}

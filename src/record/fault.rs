//! Fault injection for the IO layer, in the manner of SQLite's IO-error tests: the N-th file
//! operation of a kind fails once with a chosen error, so a test can walk a failure through
//! every write, sync and rename of a command and check what it leaves behind.
//!
//! Every file uwhunt writes goes through [`super::AtomicFile`] (whose [`Out`] counts writes)
//! or a grid unit's staging directory, and each of their operations calls [`check`] first.
//! Off (the normal case) that is one relaxed atomic load. The CLI turns it on from the
//! environment variable `UWHUNT_FAULT` (read in `cli`, as `UWHUNT_ISA` is), one process at a
//! time; it is a test seam and never changes what a command writes when it succeeds.
//!
//! Spec: `OP:N:KIND` with OP `create` | `write` | `sync` | `rename`, N counting from 1 across
//! the process, KIND `nospace` (ENOSPC) | `permission` (EACCES) | `interrupted` (EINTR); or
//! `count`, which fails nothing and prints the counts on exit (`uwhunt-fault: create=… write=…
//! sync=… rename=…`, from [`report`]) so a test can pick a middle write. An interrupted write
//! is retried by `write_all` (the contract of `std::io::Write`), so it changes nothing; an
//! interrupted sync or rename fails the command.

use std::io;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The operations that can fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// Creating a file or directory.
    Create,
    /// One `write` call into a file being written.
    Write,
    /// Syncing a finished file to disk.
    Sync,
    /// Renaming a finished file or directory to its final name.
    Rename,
}

const OPS: [(Op, &str); 4] = [
    (Op::Create, "create"),
    (Op::Write, "write"),
    (Op::Sync, "sync"),
    (Op::Rename, "rename"),
];

/// The error an injected fault raises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    NoSpace,
    Permission,
    Interrupted,
}

impl Kind {
    fn error(self) -> io::Error {
        // The same numbers on Linux and macOS.
        io::Error::from_raw_os_error(match self {
            Kind::NoSpace => 28,
            Kind::Permission => 13,
            Kind::Interrupted => 4,
        })
    }
}

/// One planned fault: the `nth` operation `op` fails with `kind` (`None`: count only).
#[derive(Debug, Clone, Copy)]
struct Plan {
    fault: Option<(Op, u64, Kind)>,
}

static ACTIVE: AtomicBool = AtomicBool::new(false);
static PLAN: OnceLock<Plan> = OnceLock::new();
static COUNTS: [AtomicU64; 4] = [const { AtomicU64::new(0) }; 4];

fn index(op: Op) -> usize {
    OPS.iter()
        .position(|(o, _)| *o == op)
        .expect("every op is listed")
}

/// Parses a spec (see the module's doc) and turns injection on for the rest of the process.
pub fn install(spec: &str) -> Result<(), String> {
    let plan = parse(spec)?;
    PLAN.set(plan)
        .map_err(|_| "fault injection is already installed".to_string())?;
    ACTIVE.store(true, Ordering::SeqCst);
    Ok(())
}

fn parse(spec: &str) -> Result<Plan, String> {
    if spec == "count" {
        return Ok(Plan { fault: None });
    }
    let bad = || {
        format!(
            "UWHUNT_FAULT={spec:?}: expected OP:N:KIND (OP create|write|sync|rename, N from 1, \
             KIND nospace|permission|interrupted) or count"
        )
    };
    let parts: Vec<&str> = spec.split(':').collect();
    let [op, n, kind] = parts[..] else {
        return Err(bad());
    };
    let op = OPS.iter().find(|(_, s)| *s == op).ok_or_else(bad)?.0;
    let n: u64 = n.parse().ok().filter(|&n| n >= 1).ok_or_else(bad)?;
    let kind = match kind {
        "nospace" => Kind::NoSpace,
        "permission" => Kind::Permission,
        "interrupted" => Kind::Interrupted,
        _ => return Err(bad()),
    };
    Ok(Plan {
        fault: Some((op, n, kind)),
    })
}

/// Called before every operation `op`: the planned fault's error when this is its turn.
#[inline]
pub fn check(op: Op) -> io::Result<()> {
    if !ACTIVE.load(Ordering::Relaxed) {
        return Ok(());
    }
    check_slow(op)
}

#[cold]
fn check_slow(op: Op) -> io::Result<()> {
    let n = COUNTS[index(op)].fetch_add(1, Ordering::SeqCst) + 1;
    match PLAN.get().and_then(|p| p.fault) {
        Some((o, nth, kind)) if o == op && nth == n => Err(kind.error()),
        _ => Ok(()),
    }
}

/// The counts so far as one line, when injection is on in count mode (the CLI prints it on
/// exit); `None` otherwise.
pub fn report() -> Option<String> {
    let plan = PLAN.get()?;
    if plan.fault.is_some() {
        return None;
    }
    let counts: Vec<String> = OPS
        .iter()
        .map(|(op, name)| format!("{name}={}", COUNTS[index(*op)].load(Ordering::SeqCst)))
        .collect();
    Some(format!("uwhunt-fault: {}", counts.join(" ")))
}

/// A file being written, whose every `write` passes [`check`] first. What
/// [`super::AtomicFile`] hands out.
#[derive(Debug)]
pub struct Out(pub(super) std::fs::File);

impl Out {
    /// Syncs the file's data and metadata to disk.
    pub fn sync_all(&self) -> io::Result<()> {
        check(Op::Sync)?;
        self.0.sync_all()
    }
}

impl io::Write for Out {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        check(Op::Write)?;
        self.0.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

impl io::Seek for Out {
    fn seek(&mut self, pos: io::SeekFrom) -> io::Result<u64> {
        self.0.seek(pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_bad_ones_are_refused_with_the_grammar() {
        let p = parse("write:3:nospace").expect("valid");
        assert_eq!(p.fault, Some((Op::Write, 3, Kind::NoSpace)));
        assert!(parse("count").expect("valid").fault.is_none());
        for bad in [
            "write:0:nospace",
            "write:3",
            "fsync:1:nospace",
            "write:1:full",
            "",
        ] {
            let e = parse(bad).expect_err(bad);
            assert!(e.contains("OP:N:KIND"), "{e}");
        }
    }

    #[test]
    fn the_errors_are_the_os_errors_they_name() {
        assert_eq!(Kind::NoSpace.error().kind(), io::ErrorKind::StorageFull);
        assert_eq!(
            Kind::Permission.error().kind(),
            io::ErrorKind::PermissionDenied
        );
        assert_eq!(Kind::Interrupted.error().kind(), io::ErrorKind::Interrupted);
    }
}

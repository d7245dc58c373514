//! The process-wide seams of the CLI: SIGINT and SIGTERM as a stop request the long commands
//! poll (`record::stop`), and `UWHUNT_FAULT`, the IO layer's fault injection for tests
//! (`record::fault`).
//!
//! The handlers are installed only by commands that poll the request (recording, exporting,
//! training, the grids), so every other command keeps the default action. A second SIGINT (a
//! second Ctrl-C) takes the default action at once: the process ends, and the atomic writers
//! still leave nothing under a final name, only a temporary file. A second SIGTERM changes
//! nothing: batch systems send it more than once (Slurm to the batch shell, which forwards it,
//! and to the job's processes) and escalate to SIGKILL themselves.

use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};

use crate::record::{fault, stop};

/// The environment variable of the fault-injection seam (see `record::fault`).
pub const FAULT_ENV: &str = "UWHUNT_FAULT";

/// The exit status of a training (or a grid's training unit) stopped by a signal after writing
/// a checkpoint to go on from: EX_TEMPFAIL of sysexits.h, "try again later" (what
/// `tools/slurm/paper.sbatch` requeues on).
pub const EXIT_CHECKPOINTED: u8 = 75;

static ARMED: AtomicBool = AtomicBool::new(false);

/// Turns fault injection on when `UWHUNT_FAULT` is set.
pub fn install_faults() -> Result<()> {
    match std::env::var(FAULT_ENV) {
        Ok(spec) if !spec.is_empty() => fault::install(&spec).map_err(anyhow::Error::msg),
        _ => Ok(()),
    }
}

/// Makes SIGINT and SIGTERM a stop request (see the module's doc).
pub fn install_stop_handlers() -> Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    // A second Ctrl-C ends the process at once. Registered first, so it sees the flag as the
    // first signal left it.
    signal_hook::flag::register_conditional_default(SIGINT, &ARMED)
        .context("cannot install a signal handler")?;
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register_usize(sig, stop::cell(), sig as usize)
            .context("cannot install a signal handler")?;
        signal_hook::flag::register(sig, &ARMED).context("cannot install a signal handler")?;
    }
    Ok(())
}

/// The exit status of an error once a signal has asked to stop: 75 for a training stopped at a
/// checkpoint, 128 + the signal for anything else (the work the signal ended, whichever error
/// type carried the request up).
pub fn exit_code(e: &anyhow::Error) -> Option<u8> {
    let signal = stop::requested()?;
    let checkpointed = e.chain().any(|c| {
        matches!(
            c.downcast_ref(),
            Some(crate::record::train::TrainError::Stopped { .. })
        )
    });
    Some(if checkpointed {
        EXIT_CHECKPOINTED
    } else {
        (128 + signal).clamp(0, 255) as u8
    })
}

/// The fault counts, in count mode (printed on exit).
pub fn fault_report() -> Option<String> {
    fault::report()
}

impl super::Command {
    /// Whether the command polls the stop request (and so installs the handlers): it writes a
    /// file or trains for long. `replay` only with `--keep-going` (which records the what-if
    /// run), `diff` only with `--rrd`.
    pub(super) fn polls_stop(&self) -> bool {
        use super::Command as C;
        match self {
            C::Record(_) | C::Export { .. } | C::Train(_) | C::Paper(_) | C::Sweep(_) => true,
            C::Replay { keep_going, .. } => *keep_going,
            C::Diff { rrd, .. } => rrd.is_some(),
            C::Info { .. } | C::Config { .. } | C::Bench(_) | C::Eval(_) => false,
        }
    }
}

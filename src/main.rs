//! The `uwhunt` binary: parse, call the library, print errors with their causes.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = uwhunt::cli::Cli::parse();
    let result = uwhunt::cli::run(cli);
    if let Some(counts) = uwhunt::cli::fault_report() {
        eprintln!("{counts}");
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of stdout has gone (`uwhunt diff a b | head -1`): nothing more to say.
        Err(e) if uwhunt::cli::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(uwhunt::cli::exit_code(&e))
        }
    }
}

//! The `uwhunt` binary: parse, call the library, print errors with their causes.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = uwhunt::cli::Cli::parse();
    match uwhunt::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(uwhunt::cli::exit_code(&e))
        }
    }
}

//! `harvest-twin`: the digital twin of a robotic green-asparagus harvester.

use clap::Parser;
use scenarios::cli::Cli;

fn main() -> std::process::ExitCode {
    match scenarios::cli::run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

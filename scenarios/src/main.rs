//! `harvest-twin`: the digital twin of a robotic green-asparagus harvester.

use clap::Parser;
use scenarios::cli::Cli;

fn main() -> std::process::ExitCode {
    // A panic is a bug, not the user's mistake: one line naming where, instead of the
    // default hook's backtrace hint (runs inside a sweep catch theirs and go on).
    std::panic::set_hook(Box::new(|info| {
        let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        eprintln!(
            "internal error{at}: {} (a bug in harvest-twin; please report it with the command line)",
            scenarios::panic_message(info.payload())
        );
    }));
    match scenarios::cli::run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

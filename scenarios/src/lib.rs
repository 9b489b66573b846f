//! Scenario files, and the commands of the `harvest-twin` binary that run them.
//!
//! A scenario (TOML, strict) deserialises straight into the parameter structs of the
//! crates that own each section: `[bed]` into [`scenes::BedParams`], `[lighting]` and
//! `[cameras]` into the renderer's, `[tractor]` into [`scenes::TractorParams`].
//!
//! The modules, by command and by shared concern:
//! - [`cli`]: the command line, one argument struct and a thin `run` per command;
//! - the commands: [`render_pass`] (`render`), [`run`], [`sweep`] (`sweep`,
//!   `sweep-merge`), [`dataset`], [`calibrate`] and [`bench`](mod@bench); `perceive` is the
//!   pipeline crate's offline runner;
//! - shared by the commands: [`scenario`] (scenario files), [`closed_loop`] (the
//!   simulated run with the pipeline or the oracle, and its report), [`gate`] (pass
//!   criteria), [`perception_score`] (scores against ground truth), [`io`] (ground
//!   truth, calibration TOML, PNG, the resumable JSONL log, MCAP) and [`progress`].
//!
//! No command module uses another's; what two commands share lives in a shared module.

/// `println!` for the commands' summaries that does not panic when stdout is closed
/// (`harvest-twin ... | head`): the results are in files already, so a summary line
/// that cannot be written is dropped.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// The message of a panic's payload (`panic!` with a literal or a formatted string).
#[must_use]
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "panic".into())
}

pub mod bench;
pub mod calibrate;
pub mod cli;
pub mod closed_loop;
pub mod dataset;
pub mod gate;
pub mod io;
pub mod losses;
pub mod perception_failures;
pub mod perception_score;
pub mod progress;
pub mod render_pass;
pub mod run;
pub mod scenario;
pub mod stats;
pub mod sweep;

pub use scenario::{RunParams, Scenario, ScenarioError};

//! Scenario files, and the commands of the `harvest-twin` binary that run them.
//!
//! A scenario (TOML, strict) deserialises straight into the parameter structs of the
//! crates that own each section: `[bed]` into [`scenes::BedParams`], `[lighting]` and
//! `[cameras]` into the renderer's, `[tractor]` into [`scenes::TractorParams`].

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

pub mod bench_cmd;
pub mod closed_loop;
pub mod dataset;
pub mod gate;
pub mod io;
pub mod mcap_out;
pub mod online_calibration;
pub mod perception_score;
pub mod progress;
pub mod render_cmd;
pub mod run_cmd;
pub mod run_report;
pub mod scenario;
pub mod sweep;
pub mod sweep_report;

pub use scenario::{RunParams, Scenario, ScenarioError};

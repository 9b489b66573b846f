//! Where the robot's targets come from in a closed-loop run (`--perception`).

/// Where the robot's targets come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Perception {
    /// The perception crate on the three rendered camera images (closed loop).
    #[default]
    Pipeline,
    /// Ground truth: the harvestable spears, with the scenario's `[oracle]` noise and
    /// latency (no rendering).
    Oracle,
}

impl Perception {
    /// Name in reports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Pipeline => "pipeline",
            Self::Oracle => "oracle",
        }
    }
}

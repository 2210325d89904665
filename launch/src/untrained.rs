//! `sa2co train` and `sa2co teach` in a build without libtorch: they say how to get one that has it.

/// Whatever follows the subcommand: this build cannot act on it.
#[derive(clap::Args)]
pub struct Unavailable {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    args: Vec<String>,
}

pub type TrainArgs = Unavailable;
pub type TeachArgs = Unavailable;

pub fn train(_: Unavailable) -> anyhow::Result<()> {
    Err(needs_libtorch("train"))
}

pub fn teach(_: Unavailable) -> anyhow::Result<()> {
    Err(needs_libtorch("teach"))
}

fn needs_libtorch(cmd: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "`sa2co {cmd}` learns with libtorch, and this sa2co was built without it. `scripts/sa2co {cmd} …` \
         installs PyTorch and builds with cargo's `train` feature; by hand: `source scripts/env.sh && \
         cargo build --release --features train`"
    )
}

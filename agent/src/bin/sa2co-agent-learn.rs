//! `sa2co-agent-learn`: the agent process of `sa2co train --cosim`, which learns while it
//! proposes ([`sa2co_agent::process::main_learning`]).

fn main() -> anyhow::Result<()> {
    sa2co_agent::process::main_learning()
}

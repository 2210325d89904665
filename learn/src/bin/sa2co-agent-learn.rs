//! `sa2co-agent-learn`: the agent process of `sa2co train --cosim`, which learns while it
//! proposes ([`sa2co_learn::process::main`]).

fn main() -> anyhow::Result<()> {
    sa2co_learn::process::main()
}

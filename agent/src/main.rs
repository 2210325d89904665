//! `sa2co-agent`: one agent process of a co-simulated run (started by `sa2co run` and `sa2co swap`;
//! [`sa2co_agent::process::main`]). The learning agent of `sa2co train --cosim` is
//! `sa2co-agent-learn`.

fn main() -> anyhow::Result<()> {
    sa2co_agent::process::main()
}

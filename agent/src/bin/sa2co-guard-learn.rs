//! `sa2co-guard-learn`: the guard process of `sa2co train --cosim`, the same process as
//! `sa2co-guard` with SA2CO's learning assessor (libtorch) for a run that trains its network.

fn main() -> anyhow::Result<()> {
    sa2co_guard::process::main("sa2co-guard-learn", Some(sa2co_agent::learning::make))
}

//! `sa2co-guard-learn`: the guard process of `sa2co train --cosim`, the same process as
//! `sa2co-guard` with SA2CO's learning assessor (libtorch) for a run that trains its network
//! ([`sa2co_learn::process::main_guard`]).

fn main() -> anyhow::Result<()> {
    sa2co_learn::process::main_guard()
}

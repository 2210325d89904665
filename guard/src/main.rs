//! `sa2co-guard`: the guard process of a co-simulated run (started by `sa2co run`). It runs the
//! exact check or a frozen network and does not link libtorch; training SA2CO's network in a
//! co-simulation takes `sa2co-guard-learn`.

fn main() -> anyhow::Result<()> {
    sa2co_guard::process::main("sa2co-guard", None)
}

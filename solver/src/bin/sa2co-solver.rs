//! `sa2co-solver`: the optimisation process of a co-simulated run ([`sa2co_solver::process`]).

fn main() -> anyhow::Result<()> {
    sa2co_solver::process::main()
}

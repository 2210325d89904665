//! `sa2co-sim`: the simulator process of a co-simulated run ([`sa2co_sim::process`]).

fn main() -> std::process::ExitCode {
    sa2co_sim::process::main()
}

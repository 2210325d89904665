//! The learners of Table III.

use crate::codes::Fallback;
use crate::guard::Mode;

choice! {
    /// The paper's learners (Table III), by the names the command line, run folders and
    /// tables use.
    pub enum Algo, "algorithm" {
        Sa2co => "sa2co",
        AcpfSac => "acpf-sac",
        Sac => "sac",
        Csac => "csac",
    }
}

impl Algo {
    /// Executes its own proposals as they are: no assessor, no optimiser.
    pub fn unguarded(self) -> bool {
        matches!(self, Algo::Sac | Algo::Csac)
    }

    /// How the guard trains this algorithm: as the paper does (the assessor alone decides; SAC
    /// and CSAC unguarded). Deployment verifies ([`Mode::Verified`]) whatever trained.
    pub fn training_mode(self) -> Mode {
        if self.unguarded() {
            Mode::Unguarded
        } else {
            Mode::Paper
        }
    }

    /// What replaces a refused proposal while it trains: eq. 26, as the paper's Algorithm 1 has it.
    pub fn training_fallback(self) -> Fallback {
        Fallback::Cost
    }
}

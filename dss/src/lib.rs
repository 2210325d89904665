//! OpenDSS input for three-phase distribution feeders (the subset of the
//! language the IEEE 13, 34 and 123 node test feeders use) and an unbalanced
//! power flow on the phase (node) admittance matrix.
//!
//! The power flow is OpenDSS's own fixed-point ("normal current injection")
//! method: the nodal admittance matrix holds every linear element, including
//! each load's nominal constant-impedance part, and is factorised once; each
//! iteration injects the source's Norton current plus the difference between
//! each load's nominal-impedance current and its actual current, and solves.
//! Reproducing the engine's formulation (not just its equations) is what lets
//! the results agree with OpenDSS to 1e-4 p.u. with the same element models,
//! and the single sparse factorisation makes a warm solve a few triangular
//! solves.
//!
//! Supported subset (anything else is refused with file, line and name):
//! statements `Clear`, `New`, `Edit`, `Class.Name.prop=value`, `~`/`More`,
//! `Redirect`, `Compile`, `Set` (DefaultBaseFrequency, VoltageBases,
//! ControlMode static/off, MaxControlIter, Tolerance, MaxIterations, Mode
//! snapshot), `Solve` (counted; the solve is the caller's), `CalcVoltageBases`,
//! `BusCoords`, `Open`; in-line RPN values such as `(8 1000 /)`; `like=`.
//! Elements: the circuit's Vsource (MVAsc/Isc or R1/X1/R0/X0), LineCode
//! (matrix or sequence form, `units`, Kron reduction), Line (line code, own
//! impedances, `switch`), Load (models 1, 2, 4, 5; wye/delta; 1–3 phase;
//! Vminpu/Vmaxpu/Vlowpu switching to constant Z as OpenDSS does), Transformer
//! (any number of windings, wye/delta, taps, %R, XHL/XHT/XLT, ppm anti-float,
//! regulators as 1-phase transformers), RegControl (static control loop with
//! LDC R/X, band, PT/CT ratios, delay ordering), Capacitor (one step, wye/delta).
//!
//! ```no_run
//! let mut f = sa2co_dss::Feeder::from_file("data/feeders/opendss/13Bus/IEEE13Nodeckt.dss").unwrap();
//! let sol = f.solve().unwrap();
//! println!("{} nodes, {} iterations, losses {} kW", f.node_names().len(), sol.iterations, f.losses().re / 1e3);
//! ```

pub mod lex;
pub mod model;
pub mod network;
pub mod script;
pub mod sparse;

pub use network::{Feeder, Solution, SolveOptions};
pub use script::Circuit;

/// Errors from reading a feeder or solving it.
#[derive(Debug, thiserror::Error)]
pub enum DssError {
    /// Bad input: where it is and what is wrong (element and property named).
    #[error("{file}:{line}: {msg}")]
    Input { file: String, line: usize, msg: String },
    /// The OS's reason is in the message, and not also a source, so a chain says it once.
    #[error("cannot read {file}: {err}")]
    Io { file: String, err: std::io::Error },
    /// The circuit is inconsistent as a whole (element named).
    #[error("{0}")]
    Model(String),
    #[error("power flow did not converge in {iterations} iterations (max change {max_change:e} p.u.)")]
    NotConverged { iterations: usize, max_change: f64 },
}

//! sa2co-nn: the network code that the agent (SAC) and the guard (security network) share, so
//! both run one implementation: [`mlp`] evaluates trained dense networks in plain Rust at
//! decision time (SIMD kernels picked at run time, [`kernel`]; int8 weights on request,
//! [`quant`]). It does not link libtorch: the deployed guard and agent use it, and training
//! (`sa2co-agent`) keeps libtorch to itself.

pub mod kernel;
pub mod mlp;
pub mod quant;
pub mod simd;

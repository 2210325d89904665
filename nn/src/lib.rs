//! sa2co-nn: the network code that the agent (SAC) and the guard (security network) share, so
//! both run one implementation: [`mlp`] evaluates trained dense networks in plain Rust at
//! decision time (SIMD kernels picked at run time, [`kernel`]; int8 weights on request,
//! [`quant`]), [`optim`] is the AdamW that trains them with libtorch and whose state goes into
//! checkpoints.

pub mod kernel;
pub mod mlp;
pub mod optim;
pub mod quant;
pub mod simd;

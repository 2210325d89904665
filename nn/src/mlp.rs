//! Dense ReLU networks evaluated in plain Rust: how trained networks run at decision time.
//!
//! Both the security network and the deployed SAC actor are a few dense layers applied to one
//! input vector. libtorch pays a dispatch of a few microseconds per operation for that; a plain
//! loop over the weights does not, and keeps the processes that only decide free of libtorch.
//! The layers run the widest SIMD kernel the CPU has ([`Kernel::best`]).

use crate::kernel::{Aligned, Kernel, Packed};
use crate::quant::{Input, IntKernel, QDense};
use anyhow::{anyhow, Result};
use std::path::Path;

/// A layer's weights: f32, or int8 ([`Precision::Int8`]).
#[derive(Debug, Clone)]
enum Layer {
    F32(Packed),
    Int8(QDense),
}

impl Layer {
    fn n_in(&self) -> usize {
        match self {
            Layer::F32(d) => d.n_in(),
            Layer::Int8(q) => q.n_in(),
        }
    }
    fn n_out(&self) -> usize {
        match self {
            Layer::F32(d) => d.n_out(),
            Layer::Int8(q) => q.n_out(),
        }
    }
}

sa2co_core::choice! {
    /// Which weights an [`Mlp`] computes with.
    #[derive(Default)]
    pub enum Precision, "precision" {
        /// f32 throughout: libtorch's forward pass to f32 rounding.
        #[default]
        F32 => "f32",
        /// Every layer with int8 weights and int8-coded inputs ([`crate::quant`]): a quarter of the
        /// memory, off by the roundings' bound.
        Int8 => "int8",
    }
}

/// `l1 → ReLU → l2 → ReLU → … → l_n`, the last layer linear.
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Layer>,
    kernel: Kernel,
    int_kernel: IntKernel,
    x: Aligned,
    h: Aligned,
}

/// Tensors as (name, shape, values).
pub type NamedTensors = [(String, Vec<usize>, Vec<f32>)];

impl Mlp {
    /// Builds from the tensors `{prefix}l{k}.weight` and `{prefix}l{k}.bias`, k = 1..=layers.
    pub fn from_tensors(prefix: &str, layers: usize, tensors: &NamedTensors) -> Result<Self> {
        let mut out: Vec<Layer> = Vec::new();
        for k in 1..=layers {
            let find = |n: String| tensors.iter().find(|t| t.0 == n).ok_or_else(|| anyhow!("the network lacks tensor {n}"));
            let w = find(format!("{prefix}l{k}.weight"))?;
            let b = find(format!("{prefix}l{k}.bias"))?;
            let [n_out, n_in] = w.1[..] else { return Err(anyhow!("{prefix}l{k}.weight has shape {:?}, expected 2-D", w.1)) };
            if b.2.len() != n_out || w.2.len() != n_out * n_in {
                return Err(anyhow!("{prefix}l{k}: {} weights and {} biases for shape {n_out} × {n_in}", w.2.len(), b.2.len()));
            }
            if let Some(prev) = out.last() {
                if prev.n_out() != n_in {
                    return Err(anyhow!("layers do not chain: {prefix}l{} gives {} outputs, {prefix}l{k} takes {n_in} inputs", k - 1, prev.n_out()));
                }
            }
            out.push(Layer::F32(Packed::new(&w.2, &b.2, n_in)));
        }
        if out.is_empty() {
            return Err(anyhow!("a network needs at least one layer"));
        }
        Ok(Mlp { layers: out, kernel: Kernel::best(), int_kernel: IntKernel::best(), x: Aligned::default(), h: Aligned::default() })
    }

    /// Reads every F32 tensor of a safetensors file.
    pub fn read_safetensors(path: &Path) -> Result<Vec<(String, Vec<usize>, Vec<f32>)>> {
        let bytes = std::fs::read(path).map_err(|e| anyhow!("reading {}: {e}", path.display()))?;
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| anyhow!("{}: {e:?}", path.display()))?;
        let mut tensors = Vec::new();
        for (name, view) in st.tensors() {
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(anyhow!("{}: tensor {name} is {:?}, expected F32", path.display(), view.dtype()));
            }
            let vals = view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            tensors.push((name.to_string(), view.shape().to_vec(), vals));
        }
        Ok(tensors)
    }

    /// The same network on another kernel (to compare kernels; [`Kernel::best`] is the default).
    pub fn with_kernel(mut self, kernel: Kernel) -> Self {
        self.kernel = kernel;
        self
    }

    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The same network on another int8 kernel (they give the same bits; this is to time them).
    pub fn with_int_kernel(mut self, kernel: IntKernel) -> Self {
        self.int_kernel = kernel;
        self
    }

    /// The same network computing with `precision` (rounding f32 weights to int8 is one way).
    pub fn with_precision(mut self, precision: Precision) -> Self {
        if precision == Precision::Int8 {
            for (k, l) in self.layers.iter_mut().enumerate() {
                if let Layer::F32(d) = l {
                    let input = if k == 0 { Input::Signed } else { Input::NonNegative };
                    *l = Layer::Int8(QDense::new(&d.weights(), d.bias(), d.n_in(), input));
                }
            }
        }
        self
    }

    pub fn n_in(&self) -> usize {
        self.layers[0].n_in()
    }
    pub fn n_out(&self) -> usize {
        self.layers[self.layers.len() - 1].n_out()
    }

    /// The network's output for `input` (which must have [`n_in`](Self::n_in) values).
    pub fn forward(&mut self, input: impl IntoIterator<Item = f32>) -> &[f32] {
        let n_in = self.n_in();
        self.x.resize(n_in);
        let mut input = input.into_iter();
        let mut count = 0;
        for (slot, v) in self.x.as_mut_slice().iter_mut().zip(&mut input) {
            *slot = v;
            count += 1;
        }
        assert_eq!(count + input.count(), n_in, "input size");
        let last = self.layers.len() - 1;
        for (k, l) in self.layers.iter_mut().enumerate() {
            match l {
                Layer::F32(d) => {
                    // The kernel writes whole blocks of rows; the padding rows are dropped.
                    self.h.resize(d.padded_out());
                    self.kernel.dense(d, self.x.as_slice(), self.h.as_mut_slice());
                    self.h.resize(d.n_out());
                }
                Layer::Int8(q) => {
                    self.h.resize(q.n_out());
                    q.forward(self.int_kernel, self.x.as_slice(), self.h.as_mut_slice());
                }
            }
            if k != last {
                // ReLU that lets NaN through (f32::max would turn it into 0 and hide a broken network).
                for v in self.h.as_mut_slice() {
                    if *v <= 0.0 {
                        *v = 0.0;
                    }
                }
            }
            std::mem::swap(&mut self.x, &mut self.h);
        }
        self.x.as_slice()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(n: &str, shape: Vec<usize>, v: Vec<f32>) -> (String, Vec<usize>, Vec<f32>) {
        (n.to_string(), shape, v)
    }

    #[test]
    fn relu_between_layers_and_none_after_the_last() {
        // y = relu(x1 − x2) − relu(x2 − x1) = x1 − x2, for any sign.
        let ts = [
            t("l1.weight", vec![2, 2], vec![1.0, -1.0, -1.0, 1.0]),
            t("l1.bias", vec![2], vec![0.0; 2]),
            t("l2.weight", vec![1, 2], vec![1.0, -1.0]),
            t("l2.bias", vec![1], vec![0.5]),
        ];
        let mut n = Mlp::from_tensors("", 2, &ts).unwrap();
        for (x1, x2) in [(3.0, 1.0), (1.0, 3.0), (-2.0, 0.0)] {
            assert_eq!(n.forward([x1, x2]), [x1 - x2 + 0.5]);
        }
    }

    #[test]
    fn shapes_that_do_not_chain_are_named() {
        let ts =
            [t("a.l1.weight", vec![3, 2], vec![0.0; 6]), t("a.l1.bias", vec![3], vec![0.0; 3]), t("a.l2.weight", vec![1, 2], vec![0.0; 2]), t("a.l2.bias", vec![1], vec![0.0])];
        let e = Mlp::from_tensors("a.", 2, &ts).unwrap_err().to_string();
        assert!(e.contains("a.l2 takes 2 inputs"), "{e}");
        let e = Mlp::from_tensors("a.", 2, &ts[..2]).unwrap_err().to_string();
        assert!(e.contains("lacks tensor a.l2.weight"), "{e}");
    }
}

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

/// Which weights an [`Mlp`] computes with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// f32 throughout: libtorch's forward pass to f32 rounding.
    #[default]
    F32,
    /// Every layer with int8 weights and int8-coded inputs ([`crate::quant`]): a quarter of the
    /// memory, off by the roundings' bound.
    Int8,
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(match self {
            Precision::F32 => "f32",
            Precision::Int8 => "int8",
        })
    }
}

impl std::str::FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "f32" => Ok(Precision::F32),
            "int8" => Ok(Precision::Int8),
            _ => Err(format!("'{s}': the precision is f32 or int8")),
        }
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

    /// The deployed shapes (SAC actor 80 → 512 → 512 → 8, security network 66 → 128 → 128 → 12)
    /// with libtorch's default initialisation, on every kernel this CPU has, against libtorch's
    /// own forward pass over a batch of inputs.
    #[test]
    fn every_kernel_gives_libtorchs_forward_pass() {
        use tch::{nn, nn::Module, Kind, Tensor};
        tch::manual_seed(11);
        for (n_in, h, n_out) in [(80, 512, 8), (66, 128, 12)] {
            let vs = nn::VarStore::new(tch::Device::Cpu);
            let r = vs.root();
            let net = nn::seq()
                .add(nn::linear(&r / "l1", n_in, h, Default::default()))
                .add_fn(|x| x.relu())
                .add(nn::linear(&r / "l2", h, h, Default::default()))
                .add_fn(|x| x.relu())
                .add(nn::linear(&r / "l3", h, n_out, Default::default()));
            let named: Vec<_> = vs
                .variables()
                .into_iter()
                .map(|(name, t)| (name, t.size().iter().map(|&d| d as usize).collect(), Vec::<f32>::try_from(t.detach().flatten(0, -1)).unwrap()))
                .collect();
            let x = Tensor::randn([32, n_in], (Kind::Float, tch::Device::Cpu)) * 2.0;
            let want = Vec::<f32>::try_from(tch::no_grad(|| net.forward(&x)).flatten(0, -1)).unwrap();
            let xs = Vec::<f32>::try_from(x.flatten(0, -1)).unwrap();
            int8_within_the_roundings_spread(&named, &xs, n_in as usize, &want);
            for kernel in Kernel::available() {
                let mut m = Mlp::from_tensors("", 3, &named).unwrap().with_kernel(kernel);
                for (row, want) in xs.chunks(n_in as usize).zip(want.chunks(n_out as usize)) {
                    let got = m.forward(row.iter().copied());
                    for (g, w) in got.iter().zip(want) {
                        // Same sums in another order: f32 rounding, relative to outputs of order 1.
                        assert!((g - w).abs() < 1e-5 * (1.0 + w.abs()), "{} {n_in}→{h}→{n_out}: {g} vs libtorch {w}", kernel.name());
                    }
                }
            }
        }
    }

    /// The int8 network against libtorch's f32 forward pass. A worst-case bound carried through
    /// three layers would pass a 10 % error, so this checks the roundings' statistics instead:
    /// each rounding is uniform within half a step (variance step²/12) and independent of the
    /// others, so a layer's own error at output o has variance Σ_i (w_oi² s_x² + x_i² s_w²)/12,
    /// and it carries Σ_i w_oi² σᵢ² of the layer before. Every output must lie within 6 σ.
    fn int8_within_the_roundings_spread(named: &NamedTensors, xs: &[f32], n_in: usize, want: &[f32]) {
        let get = |n: &str| named.iter().find(|t| t.0 == n).unwrap();
        let layers: Vec<_> = (1..=3).map(|k| (get(&format!("l{k}.weight")), get(&format!("l{k}.bias")))).collect();
        // Input step: max x / 255 after a ReLU, max |x| / 127 for the first layer's signed input.
        let own_var = |w: &[f32], x: &[f64], first: bool| -> f64 {
            let sx = if first { x.iter().fold(0.0f64, |m, &v| m.max(v.abs())) / 127.0 } else { x.iter().fold(0.0f64, |m, &v| m.max(v)) / 255.0 };
            let sw = w.iter().fold(0.0f64, |m, &v| m.max(f64::from(v).abs())) / 127.0;
            w.iter().zip(x).map(|(&a, &v)| (f64::from(a).powi(2) * sx * sx + v * v * sw * sw) / 12.0).sum()
        };
        let mut m = Mlp::from_tensors("", 3, named).unwrap().with_precision(Precision::Int8);
        for (row, want) in xs.chunks(n_in).zip(want.chunks(layers[2].1 .2.len())) {
            let (mut x, mut var): (Vec<f64>, Vec<f64>) = (row.iter().map(|&v| f64::from(v)).collect(), vec![0.0; n_in]);
            for (k, (w, b)) in layers.iter().enumerate() {
                let n = x.len();
                let rows = w.2.chunks_exact(n);
                var = rows.clone().map(|r| r.iter().zip(&var).map(|(&a, &v)| f64::from(a).powi(2) * v).sum::<f64>() + own_var(r, &x, k == 0)).collect();
                x = rows.zip(&b.2).map(|(r, &bo)| f64::from(bo) + r.iter().zip(&x).map(|(&a, &v)| f64::from(a) * v).sum::<f64>()).collect();
                if k < 2 {
                    x.iter_mut().for_each(|v| *v = v.max(0.0));
                }
            }
            let got = m.forward(row.iter().copied()).to_vec();
            for (o, (g, w)) in got.iter().zip(want).enumerate() {
                let sigma = var[o].sqrt();
                let err = (f64::from(*g) - f64::from(*w)).abs();
                assert!(err <= 6.0 * sigma + 1e-5 * (1.0 + f64::from(*w).abs()), "int8 {n_in}→…→{} output {o}: {g} vs libtorch {w}, σ {sigma}", want.len());
            }
        }
    }
}

//! Dense ReLU networks evaluated in plain Rust: how trained networks run at decision time.
//!
//! Both the security network and the deployed SAC actor are a few dense layers applied to one
//! input vector. libtorch pays a dispatch of a few microseconds per operation for that; a plain
//! loop over the weights does not, and keeps the processes that only decide free of libtorch.

use anyhow::{anyhow, Result};
use std::path::Path;

/// A dense layer, weights row-major [out × in].
#[derive(Debug, Clone)]
struct Dense {
    w: Vec<f32>,
    b: Vec<f32>,
    n_in: usize,
    n_out: usize,
}

/// `l1 → ReLU → l2 → ReLU → … → l_n`, the last layer linear.
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Dense>,
    x: Vec<f32>,
    h: Vec<f32>,
}

/// Tensors as (name, shape, values).
pub type NamedTensors = [(String, Vec<usize>, Vec<f32>)];

impl Mlp {
    /// Builds from the tensors `{prefix}l{k}.weight` and `{prefix}l{k}.bias`, k = 1..=layers.
    pub fn from_tensors(prefix: &str, layers: usize, tensors: &NamedTensors) -> Result<Self> {
        let mut out: Vec<Dense> = Vec::new();
        for k in 1..=layers {
            let find = |n: String| tensors.iter().find(|t| t.0 == n).ok_or_else(|| anyhow!("the network lacks tensor {n}"));
            let w = find(format!("{prefix}l{k}.weight"))?;
            let b = find(format!("{prefix}l{k}.bias"))?;
            let [n_out, n_in] = w.1[..] else { return Err(anyhow!("{prefix}l{k}.weight has shape {:?}, expected 2-D", w.1)) };
            if b.2.len() != n_out || w.2.len() != n_out * n_in {
                return Err(anyhow!("{prefix}l{k}: {} weights and {} biases for shape {n_out} × {n_in}", w.2.len(), b.2.len()));
            }
            if let Some(prev) = out.last() {
                if prev.n_out != n_in {
                    return Err(anyhow!("layers do not chain: {prefix}l{} gives {} outputs, {prefix}l{k} takes {n_in} inputs", k - 1, prev.n_out));
                }
            }
            out.push(Dense { w: w.2.clone(), b: b.2.clone(), n_in, n_out });
        }
        if out.is_empty() {
            return Err(anyhow!("a network needs at least one layer"));
        }
        Ok(Mlp { layers: out, x: Vec::new(), h: Vec::new() })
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

    pub fn n_in(&self) -> usize {
        self.layers[0].n_in
    }
    pub fn n_out(&self) -> usize {
        self.layers[self.layers.len() - 1].n_out
    }

    /// The network's output for `input` (which must have [`n_in`](Self::n_in) values).
    pub fn forward(&mut self, input: impl IntoIterator<Item = f32>) -> &[f32] {
        self.x.clear();
        self.x.extend(input);
        assert_eq!(self.x.len(), self.n_in(), "input size");
        let last = self.layers.len() - 1;
        for (k, l) in self.layers.iter().enumerate() {
            self.h.clear();
            for o in 0..l.n_out {
                let acc = l.b[o] + dot(&l.w[o * l.n_in..(o + 1) * l.n_in], &self.x);
                // ReLU that lets NaN through (f32::max would turn it into 0 and hide a broken network).
                self.h.push(if k == last || acc.is_nan() || acc > 0.0 { acc } else { 0.0 });
            }
            std::mem::swap(&mut self.x, &mut self.h);
        }
        &self.x
    }
}

/// Eight independent partial sums, so the compiler can keep them in one SIMD register (a single
/// running sum is a dependency chain it may not reorder).
fn dot(w: &[f32], x: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (wc, xc) = (w.chunks_exact(8), x.chunks_exact(8));
    let tail: f32 = wc.remainder().iter().zip(xc.remainder()).map(|(a, b)| a * b).sum();
    for (a, b) in wc.zip(xc) {
        for k in 0..8 {
            lanes[k] += a[k] * b[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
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

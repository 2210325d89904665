//! The security-assessment network of Section III.B, frozen, evaluated in plain Rust.
//!
//! Input: P and Q of every bus (MW, MVAr; net injection with the proposed ESS powers included).
//! Output: |V| of the high-risk buses. The network is trained with libtorch while the agent
//! trains (`sa2co_agent::security`), then frozen; inference here is a few small dense layers,
//! which is faster than a libtorch call and keeps the guard free of libtorch.
//!
//! A proposal is judged unsafe when a predicted voltage comes within `margin_pu` of a limit. The
//! margin is calibrated on held-out exact power flows (`sa2co_agent::security`) as the smallest
//! one under which no unsafe held-out sample passes.

use anyhow::{anyhow, Context, Result};
use sa2co_sim::powerflow::Injections;
use sa2co_sim::scenario::Limits;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What, besides the weights, a frozen network needs to be used: kept in `security.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SecurityMeta {
    /// Internal indices of the high-risk buses, in output order, and their external numbers.
    pub risk_bus: Vec<usize>,
    pub risk_bus_id: Vec<usize>,
    /// Input standardisation: x' = (x − mean) / std, per input.
    pub in_mean: Vec<f64>,
    pub in_std: Vec<f64>,
    /// Output scaling: V = 1 − out_scale · y (predicting the voltage drop keeps outputs near unit size).
    pub out_scale: f64,
    pub margin_pu: f64,
    /// Held-out RMSE (p.u.) when frozen.
    pub rmse_pu: f64,
    pub layers: usize,
}

/// A dense layer, weights row-major [out × in].
#[derive(Debug, Clone)]
struct Dense {
    w: Vec<f32>,
    b: Vec<f32>,
    n_in: usize,
    n_out: usize,
}

#[derive(Debug, Clone)]
pub struct SecurityNet {
    pub meta: SecurityMeta,
    layers: Vec<Dense>,
    x: Vec<f32>,
    h: Vec<f32>,
}

/// Outcome of one assessment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetVerdict {
    pub safe: bool,
    /// High-risk buses predicted within the margin of a limit.
    pub flagged: usize,
    /// Lowest and highest predicted |V| over the high-risk buses.
    pub min_pred_pu: f64,
    pub max_pred_pu: f64,
}

impl SecurityNet {
    /// Builds from weights given as (name, shape, values) with names `l{k}.weight`, `l{k}.bias`.
    pub fn from_tensors(meta: SecurityMeta, tensors: &[(String, Vec<usize>, Vec<f32>)]) -> Result<Self> {
        let mut layers = Vec::new();
        for k in 1..=meta.layers {
            let find = |n: String| tensors.iter().find(|t| t.0 == n).ok_or_else(|| anyhow!("security network lacks tensor {n}"));
            let w = find(format!("l{k}.weight"))?;
            let b = find(format!("l{k}.bias"))?;
            let [n_out, n_in] = w.1[..] else { return Err(anyhow!("l{k}.weight has shape {:?}, expected 2-D", w.1)) };
            if b.2.len() != n_out {
                return Err(anyhow!("l{k}.bias has {} values, expected {n_out}", b.2.len()));
            }
            layers.push(Dense { w: w.2.clone(), b: b.2.clone(), n_in, n_out });
        }
        let n_in = meta.in_mean.len();
        if meta.in_std.len() != n_in {
            return Err(anyhow!("security network metadata has {} input means but {} standard deviations", n_in, meta.in_std.len()));
        }
        if layers.first().map(|l| l.n_in) != Some(n_in) || layers.last().map(|l| l.n_out) != Some(meta.risk_bus.len()) {
            return Err(anyhow!("security network shape does not match its metadata ({} inputs, {} outputs)", n_in, meta.risk_bus.len()));
        }
        for pair in layers.windows(2) {
            if pair[0].n_out != pair[1].n_in {
                return Err(anyhow!("security network layers do not chain: {} outputs into {} inputs", pair[0].n_out, pair[1].n_in));
            }
        }
        Ok(SecurityNet { meta, layers, x: Vec::new(), h: Vec::new() })
    }

    /// Loads `security.json` and `security.safetensors` from a folder.
    pub fn load(dir: &Path) -> Result<Self> {
        let mp = dir.join("security.json");
        let meta: SecurityMeta =
            serde_json::from_str(&std::fs::read_to_string(&mp).with_context(|| format!("reading {}", mp.display()))?).with_context(|| format!("parsing {}", mp.display()))?;
        let wp = dir.join("security.safetensors");
        let bytes = std::fs::read(&wp).with_context(|| format!("reading {}", wp.display()))?;
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| anyhow!("{}: {e:?}", wp.display()))?;
        let mut tensors = Vec::new();
        for (name, view) in st.tensors() {
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(anyhow!("{}: tensor {name} is {:?}, expected F32", wp.display(), view.dtype()));
            }
            let vals = view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            tensors.push((name.to_string(), view.shape().to_vec(), vals));
        }
        Self::from_tensors(meta, &tensors).with_context(|| format!("loading {}", wp.display()))
    }

    /// Predicted |V| of the high-risk buses for these bus injections.
    pub fn predict(&mut self, inj: &Injections, out: &mut Vec<f64>) {
        let m = &self.meta;
        self.x.clear();
        for (i, &v) in inj.p_mw.iter().chain(&inj.q_mvar).enumerate() {
            self.x.push(((v - m.in_mean[i]) / m.in_std[i]) as f32);
        }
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
        out.clear();
        out.extend(self.x.iter().map(|&y| 1.0 - m.out_scale * f64::from(y)));
    }

    /// The switching rule: unsafe when any predicted voltage is within the margin of a limit
    /// (or not a number: a network that outputs NaN has judged nothing).
    pub fn assess(&mut self, inj: &Injections, limits: &Limits, scratch: &mut Vec<f64>) -> NetVerdict {
        self.predict(inj, scratch);
        let m = self.meta.margin_pu;
        let (lo, hi) = (limits.vmin_pu + m, limits.vmax_pu - m);
        let flagged = scratch.iter().filter(|&&v| !(v >= lo && v <= hi)).count();
        let (min, max) = scratch.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        NetVerdict { safe: flagged == 0, flagged, min_pred_pu: min, max_pred_pu: max }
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

    /// Two layers, inputs (P, Q) of one bus → y = relu(w·x) − relu(−w·x) = w·x, so V = 1 − 0.1·w·x.
    fn net(w: [f32; 2]) -> SecurityNet {
        let meta = SecurityMeta { risk_bus: vec![1], risk_bus_id: vec![2], in_mean: vec![0.0; 2], in_std: vec![1.0; 2], out_scale: 0.1, margin_pu: 0.01, rmse_pu: 0.0, layers: 2 };
        let t = |n: &str, shape: Vec<usize>, v: Vec<f32>| (n.to_string(), shape, v);
        let tensors = [
            t("l1.weight", vec![2, 2], vec![w[0], w[1], -w[0], -w[1]]),
            t("l1.bias", vec![2], vec![0.0; 2]),
            t("l2.weight", vec![1, 2], vec![1.0, -1.0]),
            t("l2.bias", vec![1], vec![0.0]),
        ];
        SecurityNet::from_tensors(meta, &tensors).unwrap()
    }

    fn verdict(n: &mut SecurityNet, p: f64) -> NetVerdict {
        let inj = Injections { p_mw: vec![p], q_mvar: vec![0.0] };
        n.assess(&inj, &Limits { vmin_pu: 0.95, vmax_pu: 1.05 }, &mut Vec::new())
    }

    #[test]
    fn the_margin_is_kept_on_both_sides() {
        let mut n = net([1.0, 0.0]);
        // V = 1 − 0.1·p: safe inside [0.96, 1.04], flagged within 0.01 of a limit.
        assert!(verdict(&mut n, 0.0).safe);
        assert!(verdict(&mut n, 0.35).safe);
        assert_eq!(verdict(&mut n, 0.45).flagged, 1);
        assert_eq!(verdict(&mut n, -0.45).flagged, 1);
    }

    #[test]
    fn a_network_that_outputs_nan_judges_nothing_safe() {
        for bad in [f32::NAN, f32::INFINITY] {
            let mut n = net([bad, 0.0]);
            let v = verdict(&mut n, 0.1);
            assert!(!v.safe && v.flagged == 1, "{bad}: {v:?}");
        }
    }
}

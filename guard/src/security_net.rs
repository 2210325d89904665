//! The security-assessment network of Section III.B, frozen, evaluated in plain Rust.
//!
//! Input: P and Q of every bus (MW, MVAr; net injection with the proposed ESS powers included).
//! Output: |V| of the high-risk buses. The network is trained with libtorch while the agent
//! trains (`sa2co_learn::security`, which depends on this crate), then frozen; inference here is a few small dense layers,
//! which is faster than a libtorch call (see [`sa2co_nn::mlp`]).
//!
//! A proposal is judged unsafe when a predicted voltage comes within `margin_pu` of a limit. The
//! margin is calibrated on held-out exact power flows (there too) as the smallest
//! one under which no unsafe held-out sample passes.

use anyhow::{anyhow, Context, Result};
use sa2co_nn::mlp::{Mlp, NamedTensors};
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

#[derive(Debug, Clone)]
pub struct SecurityNet {
    pub meta: SecurityMeta,
    net: Mlp,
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
    pub fn from_tensors(meta: SecurityMeta, tensors: &NamedTensors) -> Result<Self> {
        let net = Mlp::from_tensors("", meta.layers, tensors)?;
        let n_in = meta.in_mean.len();
        if meta.in_std.len() != n_in {
            return Err(anyhow!("security network metadata has {} input means but {} standard deviations", n_in, meta.in_std.len()));
        }
        if net.n_in() != n_in || net.n_out() != meta.risk_bus.len() {
            return Err(anyhow!("security network shape does not match its metadata ({} inputs, {} outputs)", n_in, meta.risk_bus.len()));
        }
        Ok(SecurityNet { meta, net })
    }

    /// Loads `security.json` and `security.safetensors` from a folder.
    pub fn load(dir: &Path) -> Result<Self> {
        let files = sa2co_store::SecurityFolder::new(dir);
        let mp = files.meta();
        let meta: SecurityMeta =
            serde_json::from_str(&std::fs::read_to_string(&mp).with_context(|| format!("reading {}", mp.display()))?).with_context(|| format!("parsing {}", mp.display()))?;
        let wp = files.weights();
        Self::from_tensors(meta, &Mlp::read_safetensors(&wp)?).with_context(|| format!("loading {}", wp.display()))
    }

    /// Predicted |V| of the high-risk buses for these bus injections.
    pub fn predict(&mut self, inj: &Injections, out: &mut Vec<f64>) {
        let m = &self.meta;
        let x = inj.p_mw.iter().chain(&inj.q_mvar).enumerate().map(|(i, &v)| ((v - m.in_mean[i]) / m.in_std[i]) as f32);
        let y = self.net.forward(x);
        out.clear();
        out.extend(y.iter().map(|&y| 1.0 - m.out_scale * f64::from(y)));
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

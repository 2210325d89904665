//! AdamW (Loshchilov & Hutter 2019), written out over libtorch tensors because libtorch's own
//! optimiser state cannot be saved from Rust, and `--resume` must continue exactly where a run
//! stopped: here the moments are plain tensors that go into the checkpoint.

use std::collections::HashMap;
use tch::{nn, Tensor};

/// AdamW over a var store's trainable tensors, with its moments held as tensors we can save.
pub struct AdamW {
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: i64,
    lr: f64,
    wd: f64,
}

impl AdamW {
    const B1: f64 = 0.9;
    const B2: f64 = 0.999;
    const EPS: f64 = 1e-8;

    pub fn new(vs: &nn::VarStore, lr: f64, wd: f64) -> Self {
        let mut params: Vec<(String, Tensor)> = vs.variables().into_iter().filter(|(_, t)| t.requires_grad()).collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let m = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like()).collect();
        AdamW { params, m, v, step: 0, lr, wd }
    }

    pub fn zero_grad(&mut self) {
        for (_, p) in &mut self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
    }

    pub fn backward_step(&mut self, loss: &Tensor) {
        self.zero_grad();
        loss.backward();
        self.step += 1;
        let bc1 = 1.0 - Self::B1.powi(self.step as i32);
        let bc2 = 1.0 - Self::B2.powi(self.step as i32);
        // p ← p·(1 − lr·wd) − (lr·√bc2/bc1) · m / (√v + ε·√bc2): the bias-corrected step folded
        // into two scalars, so each tensor is swept a handful of times in place.
        let step = -self.lr * bc2.sqrt() / bc1;
        let eps = Self::EPS * bc2.sqrt();
        tch::no_grad(|| {
            for (((_, p), m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.lerp_(&g, 1.0 - Self::B1);
                let _ = v.g_mul_scalar_(Self::B2).addcmul_(&(&g * (1.0 - Self::B2)), &g);
                let mut denom = v.sqrt();
                let _ = denom.g_add_scalar_(eps);
                if self.wd != 0.0 {
                    let _ = p.g_mul_scalar_(1.0 - self.lr * self.wd);
                }
                let _ = p.addcdiv_(&(&*m * step), &denom);
            }
        });
    }

    pub fn state(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = vec![(format!("{prefix}.step"), Tensor::from_slice(&[self.step]))];
        for ((name, _), (m, v)) in self.params.iter().zip(self.m.iter().zip(&self.v)) {
            out.push((format!("{prefix}.m.{name}"), m.shallow_clone()));
            out.push((format!("{prefix}.v.{name}"), v.shallow_clone()));
        }
        out
    }

    pub fn restore(&mut self, prefix: &str, saved: &HashMap<String, Tensor>) -> anyhow::Result<()> {
        let get = |k: String| saved.get(&k).ok_or_else(|| anyhow::anyhow!("optimiser state lacks {k}"));
        self.step = get(format!("{prefix}.step"))?.int64_value(&[0]);
        tch::no_grad(|| -> anyhow::Result<()> {
            for ((name, _), (m, v)) in self.params.iter().zip(self.m.iter_mut().zip(self.v.iter_mut())) {
                m.copy_(get(format!("{prefix}.m.{name}"))?);
                v.copy_(get(format!("{prefix}.v.{name}"))?);
            }
            Ok(())
        })
    }
}

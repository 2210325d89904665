//! Training the security-assessment network (Section III.B, Algorithm 1 lines 8–13) on exact
//! power-flow labels, then freezing it into the guard's plain-Rust [`SecurityNet`].
//!
//! Every fifth sample is held out. Training stops when both the running training RMSE and the
//! held-out RMSE are below `freeze_rmse_pu`. The paper froze at a loss of 1e-2, a tenth of the
//! 0.1 p.u. voltage band; we default to 1e-3 p.u. (1 % of the band), because the margin that
//! keeps unsafe proposals out grows with the network's errors.
//!
//! The margin is calibrated on the held-out set as the smallest one under which every held-out
//! sample that the exact power flow found outside the limits is judged unsafe: for a sample
//! below V_min it must exceed (lowest predicted |V| − V_min). Errors far from the limits do not
//! widen it; when the held-out set has no unsafe sample, the largest held-out error is used.

use crate::optim::AdamW;
use rand::Rng;
use sa2co_agent::train::SecurityConfig;
use sa2co_guard::security_net::{SecurityMeta, SecurityNet};
use sa2co_sim::powerflow::Injections;
use sa2co_sim::scenario::Limits;
use sa2co_store::{atomic, SecurityFolder};
use std::collections::VecDeque;
use std::path::Path;
use tch::{nn, nn::Module, Device, Kind, Tensor};

/// Held-out samples needed before the network may freeze: 2000 samples × the high-risk buses.
pub const MIN_HOLDOUT: usize = 2000;

/// V = 1 − OUT_SCALE · y: the network predicts voltage drops of order 0.1 p.u. as numbers of order 1.
const OUT_SCALE: f64 = 0.1;

pub struct SecurityTrainer {
    pub cfg: SecurityConfig,
    risk_bus: Vec<usize>,
    risk_bus_id: Vec<usize>,
    n_in: usize,
    vs: nn::VarStore,
    net: nn::Sequential,
    opt: AdamW,
    train: Vec<(Vec<f64>, Vec<f64>)>,
    holdout: Vec<(Vec<f64>, Vec<f64>)>,
    seen: usize,
    scaler: Option<(Vec<f64>, Vec<f64>)>,
    recent: VecDeque<f64>,
}

impl SecurityTrainer {
    /// `risk_bus`: internal indices of the high-risk buses; `risk_bus_id`: their external numbers.
    pub fn new(n_bus: usize, risk_bus: Vec<usize>, risk_bus_id: Vec<usize>, cfg: SecurityConfig) -> Self {
        let vs = nn::VarStore::new(Device::Cpu);
        let n_in = 2 * n_bus;
        let root = vs.root();
        let net = nn::seq()
            .add(nn::linear(&root / "l1", n_in as i64, cfg.hidden, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&root / "l2", cfg.hidden, cfg.hidden, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&root / "l3", cfg.hidden, risk_bus.len() as i64, Default::default()));
        let opt = AdamW::new(&vs, cfg.lr, 0.0);
        SecurityTrainer { cfg, risk_bus, risk_bus_id, n_in, vs, net, opt, train: Vec::new(), holdout: Vec::new(), seen: 0, scaler: None, recent: VecDeque::new() }
    }

    pub fn risk_bus(&self) -> &[usize] {
        &self.risk_bus
    }

    /// Records one exact power flow: the injections assessed and every bus's |V|.
    pub fn observe(&mut self, inj: &Injections, vm_pu: &[f64]) {
        let x: Vec<f64> = inj.p_mw.iter().chain(&inj.q_mvar).copied().collect();
        let y: Vec<f64> = self.risk_bus.iter().map(|&i| vm_pu[i]).collect();
        self.seen += 1;
        let buf = if self.seen.is_multiple_of(5) { &mut self.holdout } else { &mut self.train };
        if buf.len() < self.cfg.buffer {
            buf.push((x, y));
        } else {
            let k = self.seen % self.cfg.buffer;
            buf[k] = (x, y);
        }
    }

    fn fit_scaler(&mut self) {
        let n = self.train.len() as f64;
        let mut mean = vec![0.0; self.n_in];
        let mut var = vec![0.0; self.n_in];
        for (x, _) in &self.train {
            for (m, v) in mean.iter_mut().zip(x) {
                *m += v / n;
            }
        }
        for (x, _) in &self.train {
            for ((s, m), v) in var.iter_mut().zip(&mean).zip(x) {
                *s += (v - m) * (v - m) / n;
            }
        }
        // Buses with no load and no device have constant zero input: leave them unscaled.
        let std = var.into_iter().map(|v: f64| if v > 1e-12 { v.sqrt() } else { 1.0 }).collect();
        self.scaler = Some((mean, std));
    }

    fn tensors(&self, rows: &[&(Vec<f64>, Vec<f64>)]) -> (Tensor, Tensor) {
        let (mean, std) = self.scaler.as_ref().expect("scaler fitted before use");
        let mut xs = Vec::with_capacity(rows.len() * self.n_in);
        let mut ys = Vec::with_capacity(rows.len() * self.risk_bus.len());
        for (x, y) in rows {
            xs.extend(x.iter().zip(mean).zip(std).map(|((v, m), s)| ((v - m) / s) as f32));
            ys.extend(y.iter().map(|v| ((1.0 - v) / OUT_SCALE) as f32));
        }
        let n = rows.len() as i64;
        (Tensor::from_slice(&xs).view([n, self.n_in as i64]), Tensor::from_slice(&ys).view([n, self.risk_bus.len() as i64]))
    }

    /// Eq. 16 per sample, averaged over the batch, in p.u. of voltage.
    fn rmse(pred: &Tensor, y: &Tensor) -> Tensor {
        ((pred - y).square().mean_dim(-1, false, Kind::Float) + 1e-12).sqrt().mean(Kind::Float) * OUT_SCALE
    }

    /// One Adam step on a random batch; returns its RMSE (p.u.), or None while warming up.
    pub fn train_step(&mut self, rng: &mut impl Rng) -> Option<f64> {
        if self.train.len() < self.cfg.warmup {
            return None;
        }
        if self.scaler.is_none() {
            self.fit_scaler();
        }
        let rows: Vec<&(Vec<f64>, Vec<f64>)> = (0..self.cfg.batch).map(|_| &self.train[rng.gen_range(0..self.train.len())]).collect();
        let (x, y) = self.tensors(&rows);
        let loss = Self::rmse(&self.net.forward(&x), &y);
        self.opt.backward_step(&loss);
        let l = loss.double_value(&[]);
        self.recent.push_back(l);
        if self.recent.len() > self.cfg.window {
            self.recent.pop_front();
        }
        Some(l)
    }

    /// Running mean of the last `window` batch RMSEs.
    pub fn running_rmse(&self) -> Option<f64> {
        (self.recent.len() == self.cfg.window).then(|| self.recent.iter().sum::<f64>() / self.recent.len() as f64)
    }

    /// Errors on the held-out set: (RMSE over every sample and bus, largest |error|), p.u.
    pub fn holdout_errors(&self) -> Option<(f64, f64)> {
        if self.holdout.is_empty() || self.scaler.is_none() {
            return None;
        }
        let rows: Vec<&(Vec<f64>, Vec<f64>)> = self.holdout.iter().collect();
        let (x, y) = self.tensors(&rows);
        let pred = tch::no_grad(|| self.net.forward(&x));
        // Over every (sample, bus): the number `sa2co guard-eval` reports, stricter than eq. 16's
        // mean of per-sample RMSEs.
        let rmse = (&pred - &y).square().mean(Kind::Float).sqrt().double_value(&[]) * OUT_SCALE;
        let worst = (pred - y).abs().max().double_value(&[]) * OUT_SCALE;
        Some((rmse, worst))
    }

    /// True once training and held-out RMSE are both below the threshold, the held-out one
    /// measured on enough samples ([`MIN_HOLDOUT`]) to be trusted.
    pub fn converged(&self) -> bool {
        let t = self.cfg.freeze_rmse_pu;
        if self.holdout.len() < MIN_HOLDOUT {
            return false;
        }
        matches!((self.running_rmse(), self.holdout_errors()), (Some(r), Some((h, _))) if r < t && h < t)
    }

    /// Predicted |V| of the high-risk buses for every held-out sample, with the true ones.
    fn holdout_predictions(&self) -> Vec<(Vec<f64>, Vec<f64>)> {
        let rows: Vec<&(Vec<f64>, Vec<f64>)> = self.holdout.iter().collect();
        let (x, _) = self.tensors(&rows);
        let pred = tch::no_grad(|| self.net.forward(&x));
        let k = self.risk_bus.len();
        let flat = Vec::<f32>::try_from(pred.view([-1])).expect("flat predictions");
        flat.chunks(k).zip(&self.holdout).map(|(p, (_, y))| (p.iter().map(|&v| 1.0 - OUT_SCALE * f64::from(v)).collect(), y.clone())).collect()
    }

    /// The smallest margin that flags every unsafe held-out sample (see the module notes), plus 1e-4 p.u.
    fn calibrate_margin(&self, limits: &Limits) -> f64 {
        let mut need: Option<f64> = None;
        let mut worst_err: f64 = 0.0;
        for (pred, truth) in self.holdout_predictions() {
            let lo = pred.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = pred.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            worst_err = pred.iter().zip(&truth).map(|(p, t)| (p - t).abs()).fold(worst_err, f64::max);
            if truth.iter().any(|&v| v < limits.vmin_pu) {
                need = Some(need.unwrap_or(0.0).max(lo - limits.vmin_pu));
            }
            if truth.iter().any(|&v| v > limits.vmax_pu) {
                need = Some(need.unwrap_or(0.0).max(limits.vmax_pu - hi));
            }
        }
        need.map_or(worst_err, |m| m.max(0.0)) + 1e-4
    }

    /// The frozen network, with its margin calibrated on the held-out set.
    pub fn freeze(&self, limits: &Limits) -> anyhow::Result<SecurityNet> {
        let (rmse, _) = self.holdout_errors().ok_or_else(|| anyhow::anyhow!("the security network has not been trained yet"))?;
        let (mean, std) = self.scaler.clone().expect("trained implies scaled");
        let margin_pu = self.calibrate_margin(limits);
        let meta = SecurityMeta {
            risk_bus: self.risk_bus.clone(),
            risk_bus_id: self.risk_bus_id.clone(),
            in_mean: mean,
            in_std: std,
            out_scale: OUT_SCALE,
            margin_pu,
            rmse_pu: rmse,
            layers: 3,
        };
        let mut tensors = Vec::new();
        for (name, t) in self.vs.variables() {
            let shape: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
            let vals = Vec::<f32>::try_from(t.detach().view([-1])).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
            tensors.push((name, shape, vals));
        }
        SecurityNet::from_tensors(meta, &tensors)
    }

    /// Everything needed to continue training exactly, as one safetensors file (atomically).
    pub fn save_state(&self, path: &Path) -> anyhow::Result<()> {
        let mut named: Vec<(String, Tensor)> = self.vs.variables().into_iter().map(|(k, t)| (format!("w/{k}"), t)).collect();
        named.extend(self.opt.state("opt"));
        let rows = |set: &[(Vec<f64>, Vec<f64>)], x: bool| -> Tensor {
            let flat: Vec<f64> = set.iter().flat_map(|(a, b)| if x { a.clone() } else { b.clone() }).collect();
            Tensor::from_slice(&flat)
        };
        named.push(("train_x".into(), rows(&self.train, true)));
        named.push(("train_y".into(), rows(&self.train, false)));
        named.push(("hold_x".into(), rows(&self.holdout, true)));
        named.push(("hold_y".into(), rows(&self.holdout, false)));
        named.push(("seen".into(), Tensor::from_slice(&[self.seen as i64])));
        named.push(("recent".into(), Tensor::from_slice(&self.recent.iter().copied().collect::<Vec<f64>>())));
        if let Some((m, sd)) = &self.scaler {
            named.push(("scaler_mean".into(), Tensor::from_slice(m)));
            named.push(("scaler_std".into(), Tensor::from_slice(sd)));
        }
        atomic::write_with(path, |tmp| Tensor::write_safetensors(&named, tmp))?;
        Ok(())
    }

    /// Restores what [`save_state`](Self::save_state) wrote into a trainer built with the same shape.
    pub fn load_state(&mut self, path: &Path) -> anyhow::Result<()> {
        let saved: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?.into_iter().collect();
        let get = |k: &str| saved.get(k).ok_or_else(|| anyhow::anyhow!("{}: no tensor '{k}'", path.display()));
        tch::no_grad(|| -> anyhow::Result<()> {
            for (k, mut t) in self.vs.variables() {
                t.copy_(get(&format!("w/{k}"))?);
            }
            Ok(())
        })?;
        self.opt.restore("opt", &saved)?;
        let (nx, ny) = (self.n_in, self.risk_bus.len());
        let set = |x: &str, y: &str| -> anyhow::Result<Vec<(Vec<f64>, Vec<f64>)>> {
            let xs = Vec::<f64>::try_from(get(x)?)?;
            let ys = Vec::<f64>::try_from(get(y)?)?;
            Ok(xs.chunks(nx).zip(ys.chunks(ny)).map(|(a, b)| (a.to_vec(), b.to_vec())).collect())
        };
        self.train = set("train_x", "train_y")?;
        self.holdout = set("hold_x", "hold_y")?;
        self.seen = get("seen")?.int64_value(&[0]) as usize;
        self.recent = Vec::<f64>::try_from(get("recent")?)?.into();
        self.scaler = match (saved.get("scaler_mean"), saved.get("scaler_std")) {
            (Some(m), Some(s)) => Some((Vec::<f64>::try_from(m)?, Vec::<f64>::try_from(s)?)),
            _ => None,
        };
        Ok(())
    }

    /// Writes `security.json` and `security.safetensors` of the frozen network into `dir`.
    pub fn save_frozen(&self, dir: &Path, limits: &Limits) -> anyhow::Result<SecurityNet> {
        let net = self.freeze(limits)?;
        std::fs::create_dir_all(dir)?;
        let files = SecurityFolder::new(dir);
        atomic::write_with(&files.weights(), |tmp| self.vs.save(tmp))?;
        atomic::write_bytes(&files.meta(), serde_json::to_string_pretty(&net.meta)?.as_bytes())?;
        Ok(net)
    }
}

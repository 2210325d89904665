//! Prioritised experience replay (Schaul et al. 2016), proportional variant, on a sum tree.
//!
//! Item i is drawn with probability P(i) = p_i^α / Σ_j p_j^α, where p_i = |TD error| + ε (new
//! items get the largest priority seen so far, so each is replayed at least once soon). The bias
//! this introduces is corrected with importance-sampling weights w_i = (N·P(i))^−β, normalised by
//! the largest weight in the batch; β is annealed towards 1 by the caller.
//!
//! Each item keeps its constraint cost beside its reward (CSAC: buses outside the limits), so a
//! Lagrange multiplier that moves during training prices every stored transition at its present value.

use rand::Rng;
use std::path::Path;
use tch::Tensor;

/// A binary tree whose leaves hold priorities and whose inner nodes hold the sums below them:
/// O(log n) update and O(log n) draw by cumulative mass.
#[derive(Debug, Clone)]
pub struct SumTree {
    cap: usize,
    tree: Vec<f64>,
}

impl SumTree {
    pub fn new(cap: usize) -> Self {
        let cap = cap.next_power_of_two();
        SumTree { cap, tree: vec![0.0; 2 * cap] }
    }

    pub fn total(&self) -> f64 {
        self.tree[1]
    }

    pub fn get(&self, i: usize) -> f64 {
        self.tree[self.cap + i]
    }

    pub fn set(&mut self, i: usize, value: f64) {
        let mut k = self.cap + i;
        self.tree[k] = value;
        while k > 1 {
            k /= 2;
            self.tree[k] = self.tree[2 * k] + self.tree[2 * k + 1];
        }
    }

    /// The leaf whose cumulative range contains `mass` (0 ≤ mass < total).
    pub fn find(&self, mut mass: f64) -> usize {
        let mut k = 1;
        while k < self.cap {
            let left = self.tree[2 * k];
            if mass < left || self.tree[2 * k + 1] == 0.0 {
                k *= 2;
            } else {
                mass -= left;
                k = 2 * k + 1;
            }
        }
        k - self.cap
    }
}

/// One sampled mini-batch, flattened row-major.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub idx: Vec<usize>,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    pub cost: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub done: Vec<f32>,
    pub weight: Vec<f32>,
}

#[derive(Debug, Clone)]
pub struct PrioritizedReplay {
    pub obs_dim: usize,
    pub act_dim: usize,
    cap: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    cost: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
    tree: SumTree,
    max_priority: f64,
    pub alpha: f64,
    pub eps: f64,
}

impl PrioritizedReplay {
    pub fn new(cap: usize, obs_dim: usize, act_dim: usize, alpha: f64) -> Self {
        PrioritizedReplay {
            obs_dim,
            act_dim,
            cap,
            len: 0,
            next: 0,
            obs: vec![0.0; cap * obs_dim],
            act: vec![0.0; cap * act_dim],
            rew: vec![0.0; cap],
            cost: vec![0.0; cap],
            next_obs: vec![0.0; cap * obs_dim],
            done: vec![0.0; cap],
            tree: SumTree::new(cap),
            max_priority: 1.0,
            alpha,
            eps: 1e-6,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Stores a transition, overwriting the oldest once full.
    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: f32, cost: f32, next_obs: &[f32], done: bool) {
        let i = self.next;
        let (o, a) = (self.obs_dim, self.act_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.act[i * a..(i + 1) * a].copy_from_slice(act);
        self.rew[i] = rew;
        self.cost[i] = cost;
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.done[i] = f32::from(u8::from(done));
        self.tree.set(i, self.max_priority.powf(self.alpha));
        self.next = (i + 1) % self.cap;
        self.len = (self.len + 1).min(self.cap);
    }

    /// Probability that one draw returns item `i`.
    pub fn probability(&self, i: usize) -> f64 {
        self.tree.get(i) / self.tree.total()
    }

    /// Draws `n` items, one from each of `n` equal slices of the total mass (stratified).
    pub fn sample(&self, n: usize, beta: f64, rng: &mut impl Rng, out: &mut Batch) {
        assert!(!self.is_empty(), "sampling from an empty replay buffer");
        let (o, a) = (self.obs_dim, self.act_dim);
        out.idx.clear();
        out.obs.clear();
        out.act.clear();
        out.rew.clear();
        out.cost.clear();
        out.next_obs.clear();
        out.done.clear();
        out.weight.clear();
        let total = self.tree.total();
        let seg = total / n as f64;
        for k in 0..n {
            let mass = ((k as f64 + rng.gen::<f64>()) * seg).min(total * (1.0 - 1e-12));
            let i = self.tree.find(mass).min(self.len - 1);
            out.idx.push(i);
            out.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.act.extend_from_slice(&self.act[i * a..(i + 1) * a]);
            out.rew.push(self.rew[i]);
            out.cost.push(self.cost[i]);
            out.next_obs.extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            out.done.push(self.done[i]);
            let w = (self.len as f64 * self.probability(i)).powf(-beta);
            out.weight.push(w as f32);
        }
        let max = out.weight.iter().cloned().fold(f32::MIN, f32::max);
        for w in &mut out.weight {
            *w /= max;
        }
    }

    /// New priorities from the TD errors of the items last sampled.
    pub fn update_priorities(&mut self, idx: &[usize], td_error: &[f32]) {
        for (&i, &d) in idx.iter().zip(td_error) {
            let p = f64::from(d.abs()) + self.eps;
            self.max_priority = self.max_priority.max(p);
            self.tree.set(i, p.powf(self.alpha));
        }
    }
}

impl PrioritizedReplay {
    /// Writes the whole buffer, priorities included, as one safetensors file (atomically).
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let (n, o, a) = (self.len, self.obs_dim, self.act_dim);
        let leaves: Vec<f64> = (0..n).map(|i| self.tree.get(i)).collect();
        let ints = [self.cap as i64, n as i64, self.next as i64, o as i64, a as i64];
        let floats = [self.max_priority, self.alpha, self.eps];
        let named: Vec<(&str, Tensor)> = vec![
            ("act", Tensor::from_slice(&self.act[..n * a])),
            ("cost", Tensor::from_slice(&self.cost[..n])),
            ("done", Tensor::from_slice(&self.done[..n])),
            ("floats", Tensor::from_slice(&floats)),
            ("ints", Tensor::from_slice(&ints)),
            ("leaves", Tensor::from_slice(&leaves)),
            ("next_obs", Tensor::from_slice(&self.next_obs[..n * o])),
            ("obs", Tensor::from_slice(&self.obs[..n * o])),
            ("rew", Tensor::from_slice(&self.rew[..n])),
        ];
        sa2co_store::atomic::write_with(path, |tmp| Tensor::write_safetensors(&named, tmp))?;
        Ok(())
    }

    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let named: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?.into_iter().collect();
        let get = |k: &str| named.get(k).ok_or_else(|| anyhow::anyhow!("{}: no tensor '{k}'", path.display()));
        let ints = Vec::<i64>::try_from(get("ints")?)?;
        let floats = Vec::<f64>::try_from(get("floats")?)?;
        let [cap, n, next, o, a] = ints[..] else { anyhow::bail!("{}: 'ints' has {} values, expected 5", path.display(), ints.len()) };
        let (cap, n, next, o, a) = (cap as usize, n as usize, next as usize, o as usize, a as usize);
        let mut r = PrioritizedReplay::new(cap, o, a, floats[1]);
        r.eps = floats[2];
        r.max_priority = floats[0];
        r.len = n;
        r.next = next;
        let f32s = |k: &str| -> anyhow::Result<Vec<f32>> { Ok(Vec::<f32>::try_from(get(k)?)?) };
        r.obs[..n * o].copy_from_slice(&f32s("obs")?);
        r.next_obs[..n * o].copy_from_slice(&f32s("next_obs")?);
        r.act[..n * a].copy_from_slice(&f32s("act")?);
        r.rew[..n].copy_from_slice(&f32s("rew")?);
        r.cost[..n].copy_from_slice(&f32s("cost")?);
        r.done[..n].copy_from_slice(&f32s("done")?);
        for (i, p) in Vec::<f64>::try_from(get("leaves")?)?.into_iter().enumerate() {
            r.tree.set(i, p);
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn filled(priorities: &[f32], alpha: f64) -> PrioritizedReplay {
        let mut r = PrioritizedReplay::new(priorities.len(), 1, 1, alpha);
        for k in 0..priorities.len() {
            r.push(&[k as f32], &[0.0], 0.0, 0.0, &[0.0], false);
        }
        let idx: Vec<usize> = (0..priorities.len()).collect();
        r.update_priorities(&idx, priorities);
        r
    }

    /// Sampling frequencies match p^α/Σp^α: each count lies within 4.5 binomial standard
    /// deviations of its expectation (a false alarm has probability < 1e-4 over all items).
    #[test]
    fn sampling_frequencies_match_priorities() {
        let pr: Vec<f32> = (1..=20).map(|k| (k * k) as f32 / 10.0).collect();
        let alpha = 0.6;
        let r = filled(&pr, alpha);
        let z: f64 = pr.iter().map(|&p| (f64::from(p) + r.eps).powf(alpha)).sum();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut counts = vec![0usize; pr.len()];
        let mut b = Batch::default();
        let draws = 4000;
        for _ in 0..draws {
            r.sample(32, 0.4, &mut rng, &mut b);
            for &i in &b.idx {
                counts[i] += 1;
            }
        }
        let n = (draws * 32) as f64;
        for (i, &c) in counts.iter().enumerate() {
            let p = (f64::from(pr[i]) + r.eps).powf(alpha) / z;
            let sd = (n * p * (1.0 - p)).sqrt();
            assert!((c as f64 - n * p).abs() < 4.5 * sd, "item {i}: {c} draws, expected {:.0} ± {sd:.0}", n * p);
        }
    }

    #[test]
    fn importance_weights_follow_the_closed_form() {
        let r = filled(&[1.0, 4.0, 9.0, 16.0], 1.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut b = Batch::default();
        r.sample(4, 1.0, &mut rng, &mut b);
        // With β = 1, w ∝ 1/P(i) ∝ 1/p_i: relative to the batch's largest weight.
        let pmin = b.idx.iter().map(|&i| [1.0, 4.0, 9.0, 16.0][i]).fold(f64::MAX, f64::min);
        for (&i, &w) in b.idx.iter().zip(&b.weight) {
            let p = [1.0, 4.0, 9.0, 16.0][i];
            assert!((f64::from(w) - pmin / p).abs() < 1e-5, "item {i}: w {w}");
        }
    }

    #[test]
    fn save_and_load_keep_contents_and_priorities() {
        let mut r = filled(&[1.0, 2.0, 3.0], 0.6);
        r.push(&[7.0], &[0.5], 1.5, 2.0, &[8.0], true);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("replay.safetensors");
        r.save(&p).unwrap();
        let back = PrioritizedReplay::load(&p).unwrap();
        assert_eq!((back.len, back.next, back.max_priority), (r.len, r.next, r.max_priority));
        assert_eq!((back.obs.clone(), back.rew.clone(), back.cost.clone(), back.done.clone()), (r.obs.clone(), r.rew.clone(), r.cost.clone(), r.done.clone()));
        for i in 0..r.len {
            assert_eq!(back.probability(i), r.probability(i));
        }
    }

    #[test]
    fn ring_buffer_overwrites_the_oldest() {
        let mut r = PrioritizedReplay::new(3, 1, 1, 0.6);
        for k in 0..5 {
            r.push(&[k as f32], &[0.0], k as f32, 0.0, &[0.0], false);
        }
        assert_eq!(r.len(), 3);
        let mut rew = r.rew.clone();
        rew.sort_by(f32::total_cmp);
        assert_eq!(rew, vec![2.0, 3.0, 4.0]);
    }
}

//! SAC's update on the CPU with the backward pass written out: no autograd graph, the GEMMs
//! through libtorch (MKL) into buffers made once per batch size, weight gradients written
//! straight into the parameters' gradient tensors, and the element-wise work (ReLU masks, bias
//! sums, the squashed Gaussian and its derivatives, the losses) as loops over f32 slices.
//!
//! An autograd update spent more than half its time outside the GEMMs, on ~300 dispatched ops,
//! the graph's bookkeeping and their temporaries. This is [`crate::sac::Sac`]'s only path: its
//! tests check it against libtorch's autograd on the same losses. Every gradient is overwritten
//! here, never accumulated, so the optimiser need not zero them.

use sa2co_nn::simd;
use std::collections::HashMap;
use tch::{Device, Kind, Tensor};

pub(crate) const LOG_STD_MIN: f32 = -5.0;
pub(crate) const LOG_STD_MAX: f32 = 2.0;
const HALF_LOG_2PI: f32 = 0.918_938_5; // ½ ln 2π, as libtorch rounds the f64 scalar to f32.

/// A contiguous f32 CPU tensor of `len` elements as a slice.
///
/// SAFETY (callers): `t` is contiguous, f32, on the CPU, with `len` elements, and nothing else
/// reads or writes its storage while the slice lives (libtorch calls are not made on it then).
unsafe fn slice(t: &Tensor, len: usize) -> &[f32] {
    std::slice::from_raw_parts(t.data_ptr() as *const f32, len)
}

/// As [`slice`], mutably. SAFETY: as there, and no other slice of the storage lives.
#[allow(clippy::mut_from_ref)]
unsafe fn slice_mut(t: &Tensor, len: usize) -> &mut [f32] {
    std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, len)
}

fn host(t: &Tensor) -> bool {
    t.defined() && t.device() == Device::Cpu && t.kind() == Kind::Float && t.is_contiguous()
}

/// A buffer made here (contiguous f32 CPU, never resized: every `out=` call into it has its
/// shape), with its transpose as a view for the GEMMs.
struct Mat {
    t: Tensor,
    tr: Tensor,
    len: usize,
}

impl Mat {
    fn new(rows: usize, cols: usize) -> Mat {
        let t = Tensor::zeros([rows as i64, cols as i64], (Kind::Float, Device::Cpu));
        Mat { tr: t.tr(), len: rows * cols, t }
    }
    fn s(&self) -> &[f32] {
        // SAFETY: made contiguous f32 CPU of `len` elements in `new`; the borrow of self keeps
        // libtorch calls off it (they take `&self.t`) while the slice lives.
        unsafe { slice(&self.t, self.len) }
    }
    fn m(&mut self) -> &mut [f32] {
        // SAFETY: as in `s`, borrowed mutably.
        unsafe { slice_mut(&self.t, self.len) }
    }
}

/// One linear layer of a var store: detached handles on its weight [out × in] and bias and on
/// their gradients, sharing storage with the var store and the optimiser (which step in place).
struct Lin {
    w: Tensor,
    wt: Tensor,
    b: Tensor,
    gw: Tensor,
    gb: Tensor,
    n_in: usize,
    n_out: usize,
}

impl Lin {
    fn new(vars: &HashMap<String, Tensor>, name: &str, grads: bool) -> Lin {
        let get = |k: &str| vars.get(&format!("{name}.{k}")).unwrap_or_else(|| panic!("no tensor {name}.{k}"));
        let (w, b) = (get("weight"), get("bias"));
        let (gw, gb) = if grads { (w.grad(), b.grad()) } else { (Tensor::new(), Tensor::new()) };
        for t in [w, b].into_iter().chain(grads.then_some([&gw, &gb]).into_iter().flatten()) {
            assert!(host(t), "{name}: the hand-written update needs defined, contiguous f32 CPU tensors and gradients");
        }
        let size = w.size();
        let (w, b) = (w.detach(), b.detach());
        Lin { wt: w.tr(), w, b, gw, gb, n_in: size[1] as usize, n_out: size[0] as usize }
    }
    // SAFETY (all four): the tensors were checked contiguous f32 CPU in `new` and keep their
    // shapes; parameters change only in the optimiser's step (the targets' in the critics'),
    // gradients only here, never while one of these slices lives.
    fn w(&self) -> &[f32] {
        unsafe { slice(&self.w, self.n_in * self.n_out) }
    }
    fn gw(&mut self) -> &mut [f32] {
        unsafe { slice_mut(&self.gw, self.n_in * self.n_out) }
    }
    fn gb(&mut self) -> &mut [f32] {
        unsafe { slice_mut(&self.gb, self.n_out) }
    }
}

/// `mlp()`'s three layers.
struct Net([Lin; 3]);

impl Net {
    fn new(vars: &HashMap<String, Tensor>, prefix: &str, grads: bool) -> Net {
        Net([1, 2, 3].map(|k| Lin::new(vars, &format!("{prefix}.l{k}"), grads)))
    }

    /// out = l3(relu(l2(relu(l1(x))))), keeping the hidden activations for the backward pass.
    fn forward(&self, x: &Tensor, z: &mut Acts) {
        let [l1, l2, l3] = &self.0;
        let _ = l1.b.addmm_out(&z.h1.t, x, &l1.wt);
        relu(z.h1.m());
        let _ = l2.b.addmm_out(&z.h2.t, &z.h1.t, &l2.wt);
        relu(z.h2.m());
        let _ = l3.b.addmm_out(&z.out.t, &z.h2.t, &l3.wt);
    }

    /// A critic's (one output) backward from dL/dq down to dz1 = dL/d(first layer's output),
    /// masked; with `train`, writing the gradients of layers 3 and 2 on the way.
    fn critic_back(&mut self, dq: &[f32], z: &Acts, dz2: &mut Mat, dz1: &mut Mat, train: bool) {
        head_back(dq, self.0[2].w(), z.h2.s(), dz2.m());
        if train {
            outer_sum(dq, z.h2.s(), self.0[2].gw());
            self.0[2].gb()[0] = dq.iter().sum();
            col_sums(dz2.s(), self.0[1].gb());
            let _ = dz2.tr.mm_out(&self.0[1].gw, &z.h1.t);
        }
        let _ = dz2.t.mm_out(&dz1.t, &self.0[1].w);
        let gb1 = if train { Some(self.0[0].gb()) } else { None };
        relu_back(dz1.m(), z.h1.s(), gb1);
    }

    /// The actor's backward from dL/d(out) (in `dout`), writing every gradient; `x` its input.
    fn actor_back(&mut self, dout: &Mat, z: &Acts, x: &Tensor, dz2: &mut Mat, dz1: &mut Mat) {
        let [l1, l2, l3] = &mut self.0;
        let _ = dout.tr.mm_out(&l3.gw, &z.h2.t);
        col_sums(dout.s(), l3.gb());
        let _ = dout.t.mm_out(&dz2.t, &l3.w);
        relu_back(dz2.m(), z.h2.s(), Some(l2.gb()));
        let _ = dz2.tr.mm_out(&l2.gw, &z.h1.t);
        let _ = dz2.t.mm_out(&dz1.t, &l2.w);
        relu_back(dz1.m(), z.h1.s(), Some(l1.gb()));
        let _ = dz1.tr.mm_out(&l1.gw, x);
    }
}

simd! {
    /// ReLU that lets NaN through, as libtorch's does (a select, not a branch: the signs are
    /// random, a branch would mispredict half the time).
    fn relu(v: &mut [f32]) {
        for v in v {
            *v = if *v <= 0.0 { 0.0 } else { *v };
        }
    }
}

simd! {
    /// ReLU's backward (libtorch's threshold_backward: the gradient where the output is > 0).
    fn relu_mask(d: &mut [f32], out: &[f32]) {
        for (d, &o) in d.iter_mut().zip(out) {
            *d = if o <= 0.0 { 0.0 } else { *d };
        }
    }
}

/// [`relu_mask`], and the column sums of the result (the bias gradient) when asked.
fn relu_back(d: &mut [f32], out: &[f32], bias_grad: Option<&mut [f32]>) {
    relu_mask(d, out);
    if let Some(g) = bias_grad {
        col_sums(d, g);
    }
}

simd! {
    /// Column sums of a row-major matrix with `out.len()` columns.
    fn col_sums(m: &[f32], out: &mut [f32]) {
        out.fill(0.0);
        for row in m.chunks_exact(out.len()) {
            for (o, &v) in out.iter_mut().zip(row) {
                *o += v;
            }
        }
    }
}

simd! {
    /// A one-output layer's backward to its (ReLU) input: d[i, j] = dq[i]·w[j] where h[i, j] > 0.
    fn head_back(dq: &[f32], w: &[f32], h: &[f32], d: &mut [f32]) {
        for ((d, h), &g) in d.chunks_exact_mut(w.len()).zip(h.chunks_exact(w.len())).zip(dq) {
            for ((d, &a), &w) in d.iter_mut().zip(h).zip(w) {
                *d = if a > 0.0 { g * w } else { 0.0 };
            }
        }
    }
}

simd! {
    /// out[j] = Σ_i dq[i]·h[i, j]: a one-output layer's weight gradient.
    fn outer_sum(dq: &[f32], h: &[f32], out: &mut [f32]) {
        out.fill(0.0);
        for (h, &g) in h.chunks_exact(out.len()).zip(dq) {
            for (o, &a) in out.iter_mut().zip(h) {
                *o += g * a;
            }
        }
    }
}

/// Hidden activations and output of one pass through a network.
struct Acts {
    h1: Mat,
    h2: Mat,
    out: Mat,
}

impl Acts {
    fn new(n: usize, h: usize, out: usize) -> Acts {
        Acts { h1: Mat::new(n, h), h2: Mat::new(n, h), out: Mat::new(n, out) }
    }
}

/// A squashed Gaussian draw per row: a = tanh(mean + σ·ε), σ = exp(clamp(log σ)), and log π(a).
struct Draw {
    eps: Mat,
    a: Vec<f32>,
    std: Vec<f32>,
    logp: Vec<f32>,
}

impl Draw {
    fn new(n: usize, k: usize) -> Draw {
        Draw { eps: Mat::new(n, k), a: vec![0.0; n * k], std: vec![0.0; n * k], logp: vec![0.0; n] }
    }

    /// Draws ε as `randn_like(mean)` does (the same generator, shape and order: a chunk of the
    /// actor's output is filled as a contiguous tensor), then the action and its log-probability
    /// from the actor's output rows [mean, log σ].
    fn draw(&mut self, out: &[f32]) {
        let _ = self.eps.t.normal_(0.0, 1.0);
        let k = self.std.len() / self.logp.len();
        let eps = self.eps.s();
        for (i, row) in out.chunks_exact(2 * k).enumerate() {
            let (mut gauss, mut squash) = (0.0f32, 0.0f32);
            for j in 0..k {
                let ls = row[k + j].clamp(LOG_STD_MIN, LOG_STD_MAX);
                let s = ls.exp();
                let e = eps[i * k + j];
                let a = (row[j] + s * e).tanh();
                gauss += e * e * -0.5 - ls - HALF_LOG_2PI;
                squash += (1.0 - a * a + 1e-6).ln();
                self.a[i * k + j] = a;
                self.std[i * k + j] = s;
            }
            self.logp[i] = gauss - squash;
        }
    }

    /// dL/d(actor output) from dL/da (`ga`, n × k) and dL/d log π (`gl`, n): through tanh, the
    /// tanh correction, u = mean + σ·ε and σ = exp(log σ), zero where the clamp held log σ.
    fn backward(&self, out: &[f32], ga: &[f32], gl: &[f32], dout: &mut [f32]) {
        let k = self.std.len() / self.logp.len();
        for (i, (row, d)) in out.chunks_exact(2 * k).zip(dout.chunks_exact_mut(2 * k)).enumerate() {
            for j in 0..k {
                let ij = i * k + j;
                let a = self.a[ij];
                let one = 1.0 - a * a;
                let du = (ga[ij] + gl[i] * 2.0 * a / (one + 1e-6)) * one;
                d[j] = du;
                let held = !(LOG_STD_MIN..=LOG_STD_MAX).contains(&row[k + j]);
                d[k + j] = if held { 0.0 } else { du * self.eps.s()[ij] * self.std[ij] - gl[i] };
            }
        }
    }
}

/// What one batch size needs, made at its first update.
struct Bufs {
    n: usize,
    /// The actor's input (s′, then s) and the critics' ([s′, a′], then [s, a], then [s, a_π]).
    s: Mat,
    x: Mat,
    pi: Acts,
    /// The reference actor's outputs at s (a fine-tuning's pull, [`Hand::set_reference`]).
    pref: Acts,
    q: [Acts; 2],
    draw: Draw,
    y: Vec<f32>,
    dq: [Vec<f32>; 2],
    gl: Vec<f32>,
    ga: Vec<f32>,
    dz1: Mat,
    dz2: Mat,
    dout: Mat,
    dxa: [Mat; 2],
}

/// The batch as the update sees it (observations already normalised).
pub(crate) struct Inputs<'a> {
    pub obs: &'a [f32],
    pub act: &'a [f32],
    pub next: &'a [f32],
    /// r − λ·c, times the reward scale.
    pub rew: &'a [f32],
    pub done: &'a [f32],
    pub w: &'a [f32],
}

/// The hand-written update's handles on SAC's networks and its buffers.
pub(crate) struct Hand {
    actor: Net,
    q: [Net; 2],
    qt: [Net; 2],
    /// A frozen actor whose mean action the actor's loss may pull towards (fine-tuning).
    reference: Option<Net>,
    log_alpha_grad: Tensor,
    obs_dim: usize,
    act_dim: usize,
    /// The buffers of the two batch sizes used last (an update's and a single action's).
    // Taken out and put back at every update: boxed, each moves as a pointer.
    #[allow(clippy::vec_box)]
    bufs: Vec<Box<Bufs>>,
}

impl Hand {
    /// Handles on the var stores' tensors; their gradients must already be defined.
    pub(crate) fn new(actor: &HashMap<String, Tensor>, critic: &HashMap<String, Tensor>, target: &HashMap<String, Tensor>, log_alpha: &Tensor) -> Hand {
        let actor = Net::new(actor, "actor", true);
        let q = ["q1", "q2"].map(|p| Net::new(critic, p, true));
        let qt = ["q1", "q2"].map(|p| Net::new(target, p, false));
        let log_alpha_grad = log_alpha.grad();
        assert!(host(&log_alpha_grad) && log_alpha_grad.numel() == 1, "log_alpha needs a defined f32 CPU gradient");
        let act_dim = actor.0[2].n_out / 2;
        let obs_dim = actor.0[0].n_in;
        assert_eq!(q[0].0[0].n_in, obs_dim + act_dim);
        assert_eq!(q[0].0[0].n_out, actor.0[0].n_out, "actor and critics share the hidden width (and the scratch)");
        Hand { actor, q, qt, reference: None, log_alpha_grad, obs_dim, act_dim, bufs: Vec::new() }
    }

    /// The frozen actor (`actor.*` of `vars`, the actor's shapes) that a pull goes towards.
    pub(crate) fn set_reference(&mut self, vars: &HashMap<String, Tensor>) {
        let r = Net::new(vars, "actor", false);
        assert!(r.0.iter().zip(&self.actor.0).all(|(a, b)| (a.n_in, a.n_out) == (b.n_in, b.n_out)), "the reference actor has other shapes than the actor");
        self.reference = Some(r);
    }

    fn bufs(&mut self, n: usize) -> Box<Bufs> {
        match self.bufs.iter().position(|b| b.n == n) {
            Some(i) => self.bufs.remove(i),
            None => {
                let (o, k, h) = (self.obs_dim, self.act_dim, self.actor.0[0].n_out);
                Box::new(Bufs {
                    n,
                    s: Mat::new(n, o),
                    x: Mat::new(n, o + k),
                    pi: Acts::new(n, h, 2 * k),
                    pref: Acts::new(n, h, 2 * k),
                    q: [Acts::new(n, h, 1), Acts::new(n, h, 1)],
                    draw: Draw::new(n, k),
                    y: vec![0.0; n],
                    dq: [vec![0.0; n], vec![0.0; n]],
                    gl: vec![0.0; n],
                    ga: vec![0.0; n * k],
                    dz1: Mat::new(n, h),
                    dz2: Mat::new(n, h),
                    dout: Mat::new(n, 2 * k),
                    dxa: [Mat::new(n, k), Mat::new(n, k)],
                })
            }
        }
    }

    /// Hands buffers back, keeping the two most recent sizes.
    fn put(&mut self, z: Box<Bufs>) {
        self.bufs.insert(0, z);
        self.bufs.truncate(2);
    }

    /// Actions for rows of normalised observations: tanh(mean) when `deterministic`, else a
    /// squashed Gaussian draw (the policy that explores in training).
    pub(crate) fn act(&mut self, obs: &[f32], deterministic: bool) -> Vec<f32> {
        let (o, k) = (self.obs_dim, self.act_dim);
        let mut z = self.bufs(obs.len() / o);
        let _guard = tch::no_grad_guard();
        z.s.m().copy_from_slice(obs);
        self.actor.forward(&z.s.t, &mut z.pi);
        let a = if deterministic {
            z.pi.out.s().chunks_exact(2 * k).flat_map(|row| row[..k].iter().map(|m| m.tanh())).collect()
        } else {
            z.draw.draw(z.pi.out.s());
            z.draw.a.clone()
        };
        self.put(z);
        a
    }

    /// Behaviour cloning: Σ (tanh(mean(s)) − y)² over the rows of `obs` and `target` (n × k),
    /// and, with `grads`, the gradient of its mean, mean((tanh(μ) − y)²), into the actor's.
    pub(crate) fn imitation(&mut self, obs: &[f32], target: &[f32], grads: bool) -> f64 {
        let (o, k) = (self.obs_dim, self.act_dim);
        let n = obs.len() / o;
        let mut z = self.bufs(n);
        let Bufs { s, pi, dout, dz1, dz2, .. } = &mut *z;
        let _guard = tch::no_grad_guard();
        s.m().copy_from_slice(obs);
        self.actor.forward(&s.t, pi);
        let scale = 2.0 / (n * k) as f32;
        let mut sum = 0.0f64;
        for ((row, d), y) in pi.out.s().chunks_exact(2 * k).zip(dout.m().chunks_exact_mut(2 * k)).zip(target.chunks_exact(k)) {
            for j in 0..k {
                let t = row[j].tanh();
                let e = t - y[j];
                sum += f64::from(e * e);
                d[j] = scale * e * (1.0 - t * t);
                d[k + j] = 0.0;
            }
        }
        if grads {
            self.actor.actor_back(dout, pi, &s.t, dz2, dz1);
        }
        self.put(z);
        sum
    }

    /// The critics' step's gradients: the target from the target critics at (s′, a′ ~ π(s′)),
    /// the loss ½·(mean(w·(Q1 − y)²) + mean(w·(Q2 − y)²)). Returns the loss and Q1 − y.
    pub(crate) fn critic_grads(&mut self, b: &Inputs, gamma: f32, alpha: f32) -> (f64, Vec<f32>) {
        let n = b.w.len();
        let mut z = self.bufs(n);
        let (o, k) = (self.obs_dim, self.act_dim);
        let Bufs { s, x, pi, q, draw, y, dq, dz1, dz2, .. } = &mut *z;
        let _guard = tch::no_grad_guard();

        critics_at_policy(&self.actor, &self.qt, b.next, s, x, pi, q, draw);
        for i in 0..n {
            let qt = q[0].out.s()[i].min(q[1].out.s()[i]) - alpha * draw.logp[i];
            y[i] = b.rew[i] + gamma * (1.0 - b.done[i]) * qt;
        }

        fill_x(x.m(), b.obs, b.act, o, k);
        let mut loss = 0.0f64;
        let inv_n = 1.0 / n as f32;
        // Each critic's loss is its own: its backward follows its forward while its weights
        // are still in cache.
        for (c, net) in self.q.iter_mut().enumerate() {
            net.forward(&x.t, &mut q[c]);
            for i in 0..n {
                let d = q[c].out.s()[i] - y[i];
                loss += f64::from(b.w[i] * (d * d));
                dq[c][i] = b.w[i] * d * inv_n;
            }
            net.critic_back(&dq[c], &q[c], dz2, dz1, true);
            let _ = dz1.tr.mm_out(&net.0[0].gw, &x.t);
        }
        let td: Vec<f32> = q[0].out.s().iter().zip(y.iter()).map(|(q, y)| q - y).collect();
        self.put(z);
        (0.5 * loss / n as f64, td)
    }

    /// The actor's and the temperature's gradients, through the critics as they are now (their
    /// weights get none): mean(w·(α·log π − min(Q1, Q2)(s, a_π))) and
    /// −mean(log α·(log π + target entropy)). Returns the actor's loss and −mean(log π).
    ///
    /// With `pull` > 0 the actor's loss also has pull·m·mean((tanh μ(s) − tanh μ_ref(s))²), μ_ref
    /// the reference actor's mean, m = mean |min(Q1, Q2)(s, a_π)| held constant: TD3+BC's term
    /// (Fujimoto and Gu 2021), whose weight relative to the critics' scale does not depend on the
    /// reward's.
    pub(crate) fn actor_grads(&mut self, b: &Inputs, alpha: f32, target_entropy: f32, pull: f32) -> (f64, f64) {
        let n = b.w.len();
        let mut z = self.bufs(n);
        let (o, k) = (self.obs_dim, self.act_dim);
        let Bufs { s, x, pi, pref, q, draw, dq, gl, ga, dz1, dz2, dout, dxa, .. } = &mut *z;
        let _guard = tch::no_grad_guard();

        critics_at_policy(&self.actor, &self.q, b.obs, s, x, pi, q, draw);
        let inv_n = 1.0 / n as f32;
        let mut loss = 0.0f64;
        let mut abs_q = 0.0f64;
        for i in 0..n {
            let (q1, q2) = (q[0].out.s()[i], q[1].out.s()[i]);
            abs_q += f64::from(q1.min(q2).abs());
            loss += f64::from(b.w[i] * (alpha * draw.logp[i] - q1.min(q2)));
            gl[i] = b.w[i] * alpha * inv_n;
            // minimum's gradient goes to the smaller, half to each on a tie (as libtorch's).
            let g = -b.w[i] * inv_n;
            let (g1, g2) = if q1 < q2 {
                (g, 0.0)
            } else if q2 < q1 {
                (0.0, g)
            } else {
                (0.5 * g, 0.5 * g)
            };
            dq[0][i] = g1;
            dq[1][i] = g2;
        }
        // Q2 first: its weights are the more recently read.
        for (c, net) in self.q.iter_mut().enumerate().rev() {
            net.critic_back(&dq[c], &q[c], dz2, dz1, false);
            let _ = dz1.t.mm_out(&dxa[c].t, &net.0[0].w.narrow(1, o as i64, k as i64));
        }
        for ((g, &d1), &d2) in ga.iter_mut().zip(dxa[0].s()).zip(dxa[1].s()) {
            *g = d1 + d2;
        }
        draw.backward(pi.out.s(), ga, gl, dout.m());
        if pull > 0.0 {
            let r = self.reference.as_ref().expect("a pull needs a reference actor (set_reference)");
            r.forward(&s.t, pref);
            let weight = pull * (abs_q / n as f64) as f32;
            let scale = 2.0 * weight / (n * k) as f32;
            let mut sq = 0.0f64;
            for ((row, rrow), d) in pi.out.s().chunks_exact(2 * k).zip(pref.out.s().chunks_exact(2 * k)).zip(dout.m().chunks_exact_mut(2 * k)) {
                for j in 0..k {
                    let t = row[j].tanh();
                    let e = t - rrow[j].tanh();
                    sq += f64::from(e * e);
                    d[j] += scale * e * (1.0 - t * t);
                }
            }
            // The returned loss is a sum over n rows, divided by n below.
            loss += f64::from(weight) * sq / k as f64;
        }
        self.actor.actor_back(dout, pi, &s.t, dz2, dz1);

        let sum_logp: f64 = draw.logp.iter().map(|&l| f64::from(l)).sum();
        let g_alpha: f32 = -draw.logp.iter().map(|&l| l + target_entropy).sum::<f32>() * inv_n;
        // SAFETY: checked a one-element f32 CPU tensor in `new`; nothing else touches it now.
        unsafe { slice_mut(&self.log_alpha_grad, 1)[0] = g_alpha };
        self.put(z);
        (loss / n as f64, -sum_logp / n as f64)
    }
}

/// a ~ π(`states`) (the draw in `draw`), then both critics `qs` at [states, a] (outputs in `q`).
#[allow(clippy::too_many_arguments)]
fn critics_at_policy(actor: &Net, qs: &[Net; 2], states: &[f32], s: &mut Mat, x: &mut Mat, pi: &mut Acts, q: &mut [Acts; 2], draw: &mut Draw) {
    s.m().copy_from_slice(states);
    actor.forward(&s.t, pi);
    draw.draw(pi.out.s());
    let (o, k) = (states.len() / draw.logp.len(), draw.std.len() / draw.logp.len());
    fill_x(x.m(), states, &draw.a, o, k);
    qs[0].forward(&x.t, &mut q[0]);
    qs[1].forward(&x.t, &mut q[1]);
}

/// Rows [s, a] of the critics' input.
fn fill_x(x: &mut [f32], s: &[f32], a: &[f32], o: usize, k: usize) {
    for ((row, s), a) in x.chunks_exact_mut(o + k).zip(s.chunks_exact(o)).zip(a.chunks_exact(k)) {
        row[..o].copy_from_slice(s);
        row[o..].copy_from_slice(a);
    }
}

//! AdamW (Loshchilov & Hutter 2019), written out over libtorch tensors because libtorch's own
//! optimiser state cannot be saved from Rust, and `--resume` must continue exactly where a run
//! stopped: here the moments are plain tensors that go into the checkpoint.
//!
//! On the CPU the step is one fused pass over each parameter (read p, g, m, ṽ once; write them
//! once), where libtorch's element-wise ops would make six passes, each a dispatch and a trip
//! through memory: for SAC's 0.9 M parameters that was a quarter of the update. The pass does
//! the same f32 operations as libtorch's CPU kernels, fused multiply-adds where they use them
//! (lerp, addcmul), so it gives their result bit for bit but for a rare element one rounding
//! apart, whichever SIMD width it is compiled for at run time; a tensor not laid out for it (not
//! contiguous f32 on the CPU) takes the tensor ops.

use std::collections::HashMap;
use tch::{nn, Tensor};

/// AdamW over a var store's trainable tensors, with its moments held as tensors we can save.
///
/// The second moment is kept as ṽ = v / (1 − β2), whose update ṽ ← β2·ṽ + g² runs in place
/// without a temporary; the constants fold back into one scale on its square root.
pub struct AdamW {
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Scratch for the denominator of the tensor path, made at its first step, so
    /// later steps allocate nothing.
    denom: Vec<Option<Tensor>>,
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
        let zeros = |params: &[(String, Tensor)]| params.iter().map(|(_, p)| p.zeros_like()).collect();
        AdamW { m: zeros(&params), v: zeros(&params), denom: params.iter().map(|_| None).collect(), params, step: 0, lr, wd }
    }

    /// Back-propagates `loss` and takes one step ([`step`](Self::step)).
    pub fn backward_step(&mut self, loss: &Tensor) {
        loss.backward();
        self.step();
    }

    /// One step on the gradients already there. It consumes them: it leaves them at zero for
    /// the next backward pass (so no separate zeroing pass is needed).
    pub fn step(&mut self) {
        self.step_with(true, None);
    }

    /// One step that leaves the gradients as they are, for a caller that overwrites every one
    /// before the next step (a hand-written backward): that saves a write of each. The tensor
    /// path zeroes them all the same.
    pub fn step_keep_grads(&mut self) {
        self.step_with(false, None);
    }

    /// [`step_keep_grads`](Self::step_keep_grads), and, in the same pass over each parameter,
    /// the Polyak average of its twin of the same name in `targets` toward the new value,
    /// t ← t + τ·(p − t) as libtorch's `lerp_` (τ < ½): one read of the parameters fewer than
    /// a separate pass.
    pub fn step_keep_grads_polyak(&mut self, targets: &HashMap<String, Tensor>, tau: f64) {
        self.step_with(false, Some((targets, tau)));
    }

    fn step_with(&mut self, zero: bool, polyak: Option<(&HashMap<String, Tensor>, f64)>) {
        self.step += 1;
        let bc1 = 1.0 - Self::B1.powi(self.step as i32);
        let bc2 = 1.0 - Self::B2.powi(self.step as i32);
        // p ← p·(1 − lr·wd) − lr · (m / bc1) / (√(v / bc2) + ε), with v = (1 − β2)·ṽ, written as
        // p ← p + m / d, d = a·√ṽ + b: a = −bc1·√((1 − β2)/bc2)/lr, b = −bc1·ε/lr.
        let a = -bc1 * ((1.0 - Self::B2) / bc2).sqrt() / self.lr;
        let b = -bc1 * Self::EPS / self.lr;
        let c = Step {
            b1c: (1.0 - Self::B1) as f32,
            b2: Self::B2 as f32,
            a: a as f32,
            b: b as f32,
            decay: (self.wd != 0.0).then_some((1.0 - self.lr * self.wd) as f32),
            zero,
            tau: polyak.map_or(0.0, |p| p.1 as f32),
        };
        tch::no_grad(|| {
            for ((((name, p), m), v), d) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v).zip(&mut self.denom) {
                let mut g = p.grad();
                if !g.defined() {
                    continue;
                }
                let mut t = polyak.map(|(ts, _)| ts.get(name.as_str()).unwrap_or_else(|| panic!("no Polyak twin for {name}")).shallow_clone());
                let host = |t: &Tensor| t.device() == tch::Device::Cpu && t.kind() == tch::Kind::Float && t.is_contiguous();
                let n = p.numel();
                if host(p) && host(&g) && host(m) && host(v) && t.as_ref().is_none_or(|t| host(t) && t.numel() == n) {
                    // SAFETY: four (five with the twin) distinct contiguous f32 CPU tensors of n
                    // elements (m, ṽ were made by zeros_like(p), g by autograd for p, the twin is
                    // another var store's); no graph holds them during the step.
                    unsafe {
                        let s = |t: &Tensor| std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, n);
                        let none: &mut [f32] = &mut [];
                        fused(s(p), s(&g), s(m), s(v), t.as_ref().map_or(none, |t| s(t)), c);
                    }
                } else {
                    let d = d.get_or_insert_with(|| p.zeros_like());
                    tensor_step(p, &mut g, m, v, d, (a, b, self.lr * self.wd));
                    if let Some(t) = &mut t {
                        let _ = t.lerp_(p, f64::from(c.tau));
                    }
                }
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

/// The same step as libtorch element-wise ops, for tensors the fused pass cannot take; `k` = (a, b, lr·wd).
fn tensor_step(p: &mut Tensor, g: &mut Tensor, m: &mut Tensor, v: &mut Tensor, d: &mut Tensor, k: (f64, f64, f64)) {
    let _ = m.lerp_(g, 1.0 - AdamW::B1);
    let _ = v.g_mul_scalar_(AdamW::B2).addcmul_(g, g);
    let _ = v.sqrt_out(d);
    let _ = d.g_mul_scalar_(k.0).g_add_scalar_(k.1);
    if k.2 != 0.0 {
        let _ = p.g_mul_scalar_(1.0 - k.2);
    }
    let _ = p.addcdiv_(m, d);
    let _ = g.zero_();
}

/// One step's constants, in f32 as libtorch applies scalars to f32 tensors.
#[derive(Clone, Copy)]
struct Step {
    /// 1 − β1 (the weight of `lerp`), β2, the denominator's a and b, and 1 − lr·wd if decaying.
    b1c: f32,
    b2: f32,
    a: f32,
    b: f32,
    decay: Option<f32>,
    /// Whether the pass leaves the gradient at zero.
    zero: bool,
    /// τ of the Polyak average, when there are twins.
    tau: f32,
}

sa2co_nn::simd! {
    /// The step over one parameter (and its Polyak twin `t`, unless empty), with the widest SIMD
    /// this CPU has (the same result on each).
    ///
    /// Element by element what the tensor path does: m.lerp_(g, 1 − β1) (libtorch's fma(w, g − m, m)
    /// for w < ½), ṽ ← fma(g, g, β2·ṽ) (addcmul_), d = a·√ṽ + b, p ← p·(1 − lr·wd), p ← p + m / d;
    /// then g ← 0 if asked; then the twin t ← fma(τ, p − t, t) (lerp_), if there is one.
    fn fused(p: &mut [f32], g: &mut [f32], m: &mut [f32], v: &mut [f32], t: &mut [f32], c: Step) {
        #[inline(always)]
        fn one(p: &mut f32, g: &mut f32, m: &mut f32, v: &mut f32, c: Step) {
            *m = c.b1c.mul_add(*g - *m, *m);
            *v = g.mul_add(*g, *v * c.b2);
            let d = c.a * v.sqrt() + c.b;
            if let Some(k) = c.decay {
                *p *= k;
            }
            *p += *m / d;
            if c.zero {
                *g = 0.0;
            }
        }
        let all = p.iter_mut().zip(g.iter_mut()).zip(m.iter_mut()).zip(v.iter_mut());
        if t.is_empty() {
            for (((p, g), m), v) in all {
                one(p, g, m, v, c);
            }
        } else {
            for ((((p, g), m), v), t) in all.zip(t.iter_mut()) {
                one(p, g, m, v, c);
                *t = c.tau.mul_add(*p - *t, *t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With a constant gradient g the bias-corrected moments are exactly g and g², so every step
    /// is p ← p·(1 − lr·wd) − lr·g/(|g| + ε) (Loshchilov & Hutter, Algorithm 2).
    #[test]
    fn constant_gradient_steps_follow_the_closed_form() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let p = vs.root().var("p", &[3], nn::Init::Const(0.5));
        let g = Tensor::from_slice(&[2.0f32, -0.25, 1e-3]);
        let (lr, wd) = (0.01, 0.1);
        let mut opt = AdamW::new(&vs, lr, wd);
        let mut want = [0.5f64; 3];
        for _ in 0..20 {
            opt.backward_step(&(&p * &g).sum(tch::Kind::Float));
            for (w, gk) in want.iter_mut().zip([2.0f64, -0.25, 1e-3]) {
                *w = *w * (1.0 - lr * wd) - lr * gk / (gk.abs() + AdamW::EPS);
            }
        }
        let got = Vec::<f32>::try_from(&p).unwrap();
        for k in 0..3 {
            assert!((f64::from(got[k]) - want[k]).abs() < 1e-5, "{got:?} vs {want:?}");
        }
    }

    /// The fused pass against libtorch's element-wise ops (the path other devices take), on
    /// random moments and gradients of many sizes (SIMD tails included): within a few roundings
    /// (an element rounded differently once in m, then in the step that uses it), and bit for bit
    /// almost everywhere. The draws come from libtorch's global generator, which the other tests
    /// of this binary share, so they differ from run to run.
    #[test]
    fn the_fused_pass_gives_libtorchs_element_wise_step() {
        tch::manual_seed(5);
        // A step's constants of the size SAC's give (lr 2e-4 at step 10): updates m/d ≈ 1e-3·p.
        let (a, b, lrwd) = (-1000.0, -0.03, 2e-6);
        let (mut exact, mut total) = (0, 0);
        for n in (1..=40).chain([1000, 4099]) {
            let r = |s: f64| Tensor::randn([n], (tch::Kind::Float, tch::Device::Cpu)) * s;
            let (p, g, m, v) = (r(1.0), r(0.1), r(0.05), r(0.01).square());
            let (mut p1, mut g1, mut m1, mut v1, mut d) = (p.copy(), g.copy(), m.copy(), v.copy(), p.zeros_like());
            tensor_step(&mut p1, &mut g1, &mut m1, &mut v1, &mut d, (a, b, lrwd));
            let (mut p2, mut g2, mut m2, mut v2) =
                (Vec::<f32>::try_from(&p).unwrap(), Vec::<f32>::try_from(&g).unwrap(), Vec::<f32>::try_from(&m).unwrap(), Vec::<f32>::try_from(&v).unwrap());
            let c = Step { b1c: (1.0 - AdamW::B1) as f32, b2: AdamW::B2 as f32, a: a as f32, b: b as f32, decay: Some((1.0 - lrwd) as f32), zero: true, tau: 0.0 };
            fused(&mut p2, &mut g2, &mut m2, &mut v2, &mut [], c);
            for (name, want, got) in [("p", &p1, &p2), ("m", &m1, &m2), ("v", &v1, &v2)] {
                let want = Vec::<f32>::try_from(want).unwrap();
                for (i, (w, x)) in want.iter().zip(got).enumerate() {
                    assert!((w - x).abs() <= 4.0 * f32::EPSILON * w.abs(), "{name} n={n} [{i}]: {x} vs libtorch {w}");
                    exact += usize::from(w == x);
                    total += 1;
                }
            }
            assert!(g2.iter().all(|&x| x == 0.0) && g1.abs().max().double_value(&[]) == 0.0);
        }
        // The same operations: all but a rare element (rounded once differently) agree bit for bit.
        assert!(exact * 1000 >= total * 999, "{exact} of {total} bit for bit");
    }
}

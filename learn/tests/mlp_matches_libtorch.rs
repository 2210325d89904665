//! The plain-Rust forward pass of sa2co-nn against libtorch's, the independent implementation
//! the networks are trained with (here, on the training side, because the deployed crate does
//! not link libtorch).

use sa2co_nn::kernel::Kernel;
use sa2co_nn::mlp::{Mlp, NamedTensors, Precision};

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
        let named: Vec<_> =
            vs.variables().into_iter().map(|(name, t)| (name, t.size().iter().map(|&d| d as usize).collect(), Vec::<f32>::try_from(t.detach().flatten(0, -1)).unwrap())).collect();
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

//! Dense layers with int8 weights and int8-coded inputs: `y = b + s_w[o] · s_x · Σ q_w[o,i] ·
//! q_x[i]`, with one scale per weight row (s_w = max |w| / 127) and one per input vector (see
//! [`Input`]: 0–255 after a ReLU, −127…127 for an input of either sign).
//!
//! Why: the deployed actor's 1.23 MB of f32 weights do not stay in a 1.25 MB L2 beside the rest
//! of a process, so each decision streams them from L3 (~20 µs on the 512 × 512 layer); as int8
//! the layer is 0.26 MB. The products are summed in i32, which is exact, so every kernel (VNNI,
//! AVX2, portable) gives the same bits; only the rounding to int8 differs from f32, by at most
//! Σ_i |w_i| s_x/2 + |x_i| s_w/2 + s_w s_x/4 per row (the tests check it).

use crate::kernel::{panel_cell, panel_width, PANEL, ROWS};

/// Inputs per group: `vpdpbusd` sums four u8 × i8 products into each i32 lane of a block's
/// `ROWS`; a group is one column of the panel layout ([`panel_cell`]).
const GROUP: usize = 4;

/// Which integer kernel runs the dot products; only constructed for sets the CPU has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Vnni,
}

/// An int8 dot-product kernel this CPU can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IntKernel(Isa);

impl IntKernel {
    /// The fastest kernel this CPU runs.
    pub fn best() -> IntKernel {
        *Self::available().last().expect("the portable kernel is always there")
    }

    /// Every kernel this CPU runs, the portable one first, the fastest last.
    pub fn available() -> Vec<IntKernel> {
        #[allow(unused_mut)]
        let mut out = vec![IntKernel(Isa::Portable)];
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx2") {
                out.push(IntKernel(Isa::Avx2));
            }
            if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512vnni") {
                out.push(IntKernel(Isa::Vnni));
            }
        }
        out
    }

    pub fn name(self) -> &'static str {
        match self.0 {
            Isa::Portable => "int8-portable",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => "int8-avx2",
            #[cfg(target_arch = "x86_64")]
            Isa::Vnni => "int8-avx512vnni",
        }
    }

    /// The i32 sums of every row block over the packed weights `q` (see [`QDense`]) and the
    /// u8 inputs `x` (`groups · GROUP` of them); `acc` has `ROWS` lanes per block.
    fn dots(self, q: &[i8], x: &[u8], acc: &mut [i32]) {
        debug_assert!(x.len().is_multiple_of(GROUP) && acc.len().is_multiple_of(ROWS) && q.len() == x.len() * acc.len());
        match self.0 {
            Isa::Portable => portable(q, x, acc),
            // SAFETY: a kernel with this Isa exists only once `available` detected the features.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { avx2(q, x, acc) },
            #[cfg(target_arch = "x86_64")]
            Isa::Vnni => unsafe { x86::dots_vnni(q, x, acc) },
        }
    }
}

#[inline(always)]
fn portable(q: &[i8], x: &[u8], acc: &mut [i32]) {
    // Panel by panel, in the order the weights are stored.
    for (qp, ap) in q.chunks(x.len() * ROWS * PANEL).zip(acc.chunks_mut(ROWS * PANEL)) {
        ap.fill(0);
        for (qg, xg) in qp.chunks_exact(ap.len() * GROUP).zip(x.chunks_exact(GROUP)) {
            let xs: [i32; GROUP] = std::array::from_fn(|j| i32::from(xg[j]));
            for (a, qr) in ap.iter_mut().zip(qg.chunks_exact(GROUP)) {
                *a += (0..GROUP).map(|j| i32::from(qr[j]) * xs[j]).sum::<i32>();
            }
        }
    }
}

/// The portable loop compiled for AVX2 (exact i32 arithmetic, as every kernel here).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2(q: &[i8], x: &[u8], acc: &mut [i32]) {
    portable(q, x, acc)
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{panel_width, GROUP, PANEL, ROWS};
    use std::arch::x86_64::*;

    /// How far ahead of its reads the kernel asks for weights, in bytes: the hardware's L2
    /// prefetcher alone left `vpdpbusd` waiting on loads (5.6 µs against 3.9 µs for 512 × 512).
    const PREFETCH: usize = 2048;

    /// # Safety
    /// The CPU must have AVX-512F and VNNI; the lengths are as [`super::IntKernel::dots`] says.
    #[target_feature(enable = "avx512f,avx512vnni")]
    pub unsafe fn dots_vnni(q: &[i8], x: &[u8], acc: &mut [i32]) {
        let blocks = acc.len() / ROWS;
        let panel = x.len() * ROWS * PANEL;
        for p in 0..blocks.div_ceil(PANEL) {
            let (q, acc) = (&q[p * panel..], &mut acc[p * PANEL * ROWS..]);
            // At least eight chains of `vpdpbusd` in flight to hide its five cycles of latency:
            // a narrow panel splits the inputs among several sets of sums.
            match panel_width(p, blocks) / ROWS {
                8 => panel_of::<8, 1>(q, x, acc),
                7 => panel_of::<7, 2>(q, x, acc),
                6 => panel_of::<6, 2>(q, x, acc),
                5 => panel_of::<5, 2>(q, x, acc),
                4 => panel_of::<4, 2>(q, x, acc),
                3 => panel_of::<3, 3>(q, x, acc),
                2 => panel_of::<2, 4>(q, x, acc),
                _ => panel_of::<1, 8>(q, x, acc),
            }
        }
    }

    /// A panel of K blocks, its weights read as one stream: K · H sums in registers, set h
    /// taking the groups g ≡ h (mod H), each broadcast of x serving K; added up at the end
    /// (i32, so exactly).
    #[inline]
    #[target_feature(enable = "avx512f,avx512vnni")]
    unsafe fn panel_of<const K: usize, const H: usize>(q: &[i8], x: &[u8], acc: &mut [i32]) {
        const { assert!(K <= PANEL && K * H <= 24) };
        let (qp, xp, groups) = (q.as_ptr(), x.as_ptr(), x.len() / GROUP);
        let cell = ROWS * GROUP;
        let mut s = [[_mm512_setzero_si512(); K]; H];
        let step = |s: &mut [__m512i; K], g: usize| {
            // Four inputs in every lane; lane r of the weights holds row r's four.
            let xv = _mm512_set1_epi32((xp.add(g * GROUP) as *const i32).read_unaligned());
            let qg = qp.add(g * K * cell);
            for (b, sb) in s.iter_mut().enumerate() {
                *sb = _mm512_dpbusd_epi32(*sb, xv, _mm512_loadu_si512(qg.add(b * cell) as *const _));
            }
        };
        let full = groups - groups % H;
        for g in (0..full).step_by(H) {
            // One line ahead per line read (a hint: past the end it fetches nothing harmful).
            for l in 0..H * K {
                _mm_prefetch::<_MM_HINT_T0>(qp.wrapping_add((g * K + l) * cell + PREFETCH));
            }
            for (h, sh) in s.iter_mut().enumerate() {
                step(sh, g + h);
            }
        }
        for g in full..groups {
            step(&mut s[0], g);
        }
        for b in 0..K {
            let sum = s[1..].iter().fold(s[0][b], |t, sh| _mm512_add_epi32(t, sh[b]));
            _mm512_storeu_si512(acc.as_mut_ptr().add(b * ROWS) as *mut _, sum);
        }
    }
}

/// What a layer's input can be, and so how it is coded in u8.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// x ≥ 0 (a ReLU's output): codes round(x / s_x) in 0..=255, s_x = max x / 255.
    NonNegative,
    /// Any sign (a normalised observation): codes round(x / s_x) in −127..=127, s_x = max |x| /
    /// 127, stored plus 128 (`vpdpbusd` takes u8); each row's sum then drops 128 · Σ_i q_i.
    Signed,
}

impl Input {
    /// (lowest code, highest code, shift to u8); the highest code stands for max |x|.
    fn coding(self) -> (f32, f32, f32) {
        match self {
            Input::NonNegative => (0.0, 255.0, 0.0),
            Input::Signed => (-127.0, 127.0, 128.0),
        }
    }

    /// s_x for an input whose largest magnitude is `max_abs` (for a ReLU's output, its largest
    /// value); 1 when it is all zero, whose codes are then all 0.
    fn scale(self, max_abs: f32) -> f32 {
        if max_abs > 0.0 {
            max_abs / self.coding().1
        } else {
            1.0
        }
    }
}

/// A dense layer with int8 weights and u8-coded inputs.
#[derive(Debug, Clone)]
pub struct QDense {
    /// Packed for the kernels ([`panel_cell`], a column per group of `GROUP` inputs, each row's
    /// `GROUP` weights together in its cell). Zero past n_in and n_out.
    q: Vec<i8>,
    /// Per row: max |w| / 127.
    scale: Vec<f32>,
    /// Per row: what the shift of the codes adds to its sum (0 for non-negative inputs).
    offset: Vec<i32>,
    b: Vec<f32>,
    n_in: usize,
    input: Input,
    /// The input as u8 codes (zero past n_in) and the i32 sums, kept to avoid allocating per call.
    xq: Vec<u8>,
    acc: Vec<i32>,
}

impl QDense {
    /// Rounds f32 weights (row-major [n_out × n_in]) to int8 rows.
    pub fn new(w: &[f32], b: &[f32], n_in: usize, input: Input) -> QDense {
        let n_out = b.len();
        assert_eq!(w.len(), n_out * n_in, "QDense: {} weights for {n_out} × {n_in}", w.len());
        let (groups, blocks) = (n_in.div_ceil(GROUP), n_out.div_ceil(ROWS));
        let mut q = vec![0i8; blocks * groups * ROWS * GROUP];
        let (mut scale, mut offset) = (vec![0.0f32; n_out], vec![0i32; n_out]);
        let shift = input.coding().2 as i32;
        for (o, row) in w.chunks_exact(n_in).enumerate() {
            let m = row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let s = if m > 0.0 { m / 127.0 } else { 1.0 };
            scale[o] = s;
            for (i, &v) in row.iter().enumerate() {
                let c = (v / s).round().clamp(-127.0, 127.0) as i8;
                q[panel_cell(o, i / GROUP, groups, blocks) * GROUP + i % GROUP] = c;
                offset[o] += shift * i32::from(c);
            }
        }
        // Padding inputs code 0 whatever the shift, so they add nothing.
        QDense { q, scale, offset, b: b.to_vec(), n_in, input, xq: vec![0; groups * GROUP], acc: vec![0; blocks * ROWS] }
    }

    pub fn n_in(&self) -> usize {
        self.n_in
    }
    pub fn n_out(&self) -> usize {
        self.b.len()
    }

    /// y = W·x + b (`x.len() == n_in`; a negative input to a non-negative layer counts as 0). A
    /// NaN or infinite input makes every output NaN, so a broken network shows, as in the f32
    /// layers.
    pub fn forward(&mut self, kernel: IntKernel, x: &[f32], y: &mut [f32]) {
        assert!(x.len() == self.n_in && y.len() == self.n_out(), "QDense: {} inputs, {} outputs for {} × {}", x.len(), y.len(), self.n_out(), self.n_in);
        let mut m = [0.0f32; 2];
        max_abs_and_nan(x, &mut m);
        // m[1] is NaN when any input is NaN or infinite.
        if m[1] != 0.0 {
            y.fill(f32::NAN);
            return;
        }
        let sx = self.input.scale(m[0]);
        let (lo, hi, shift) = self.input.coding();
        quantize_input(x, 1.0 / sx, lo, hi, shift, &mut self.xq[..self.n_in]);
        kernel.dots(&self.q, &self.xq, &mut self.acc);
        epilogue(&self.acc[..y.len()], &self.offset, &self.scale, &self.b, sx, y);
    }
}

crate::simd! {
    /// out = [max |x|, 0 if every x is finite else NaN], lane-wise with no branch (x · 0 is NaN
    /// exactly for a NaN or infinite x), so that the compiler keeps both in vectors.
    fn max_abs_and_nan(x: &[f32], out: &mut [f32; 2]) {
        let (mut a, mut z) = ([0.0f32; 16], [0.0f32; 16]);
        let chunks = x.chunks_exact(16);
        for &v in chunks.remainder() {
            a[0] = if v.abs() > a[0] { v.abs() } else { a[0] };
            z[0] += v * 0.0;
        }
        for c in chunks {
            for k in 0..16 {
                a[k] = if c[k].abs() > a[k] { c[k].abs() } else { a[k] };
                z[k] += c[k] * 0.0;
            }
        }
        *out = [a.iter().fold(0.0f32, |m, &v| m.max(v)), z.iter().sum()];
    }
}

crate::simd! {
    /// u8 codes round(x / s_x) (ties to even) clamped to lo..=hi, plus shift; x is finite.
    fn quantize_input(x: &[f32], inv: f32, lo: f32, hi: f32, shift: f32, out: &mut [u8]) {
        for (o, &v) in out.iter_mut().zip(x) {
            let c = (v * inv).round_ties_even().clamp(lo, hi) + shift;
            // SAFETY: c is a whole number in [0, 255] (the caller rules out NaN).
            *o = unsafe { c.to_int_unchecked::<i32>() } as u8;
        }
    }
}

crate::simd! {
    /// y = b + s_w · s_x · (acc − offset), per row.
    fn epilogue(acc: &[i32], offset: &[i32], scale: &[f32], b: &[f32], sx: f32, y: &mut [f32]) {
        for ((((yo, &a), &d), &s), &bo) in y.iter_mut().zip(acc).zip(offset).zip(scale).zip(b) {
            *yo = bo + s * sx * (a - d) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A bound on |forward(x) − (W·x + b)| for row `w_row` from the two roundings alone (each
    /// quantised weight within s_w/2 of its value, each input within s_x/2):
    /// Σ_i |w_i| s_x/2 + |x_i| s_w/2 + s_w s_x/4, f32 arithmetic aside.
    fn error_bound(w_row: &[f32], x: &[f32], input: Input) -> f64 {
        let max_abs = x.iter().fold(0.0f64, |m, &v| m.max(f64::from(v).abs()));
        let sx = max_abs / if input == Input::Signed { 127.0 } else { 255.0 };
        let m = w_row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let sw = f64::from(m) / 127.0;
        w_row.iter().zip(x).map(|(&w, &v)| f64::from(w).abs() * sx / 2.0 + f64::from(v).abs() * sw / 2.0 + sw * sx / 4.0).sum()
    }

    /// Every int8 kernel against the exact f64 sum W·x + b, within the roundings' bound, over
    /// shapes with every kind of padding; and every kernel gives the same bits (i32 sums are exact).
    #[test]
    fn every_int8_kernel_is_within_the_rounding_bound_and_they_agree() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        // Panels of every width from one block to eight, input counts that do and do not fill
        // the kernel's sets of groups.
        for (n_out, n_in) in [(1, 1), (3, 7), (8, 64), (9, 65), (17, 130), (40, 9), (64, 66), (90, 13), (112, 23), (200, 70), (512, 512), (8, 512)] {
            let w: Vec<f32> = (0..n_out * n_in).map(|_| rng.gen_range(-0.2..0.2)).collect();
            let b: Vec<f32> = (0..n_out).map(|_| rng.gen_range(-1.0..1.0)).collect();
            // ReLU outputs (non-negative, a third of them exactly 0), and inputs of any sign.
            let relu: Vec<f32> = (0..n_in).map(|_| rng.gen_range(-1.0f32..2.0).max(0.0)).collect();
            let any: Vec<f32> = (0..n_in).map(|_| rng.gen_range(-3.0f32..2.0)).collect();
            for (input, x) in [(Input::NonNegative, relu), (Input::Signed, any)] {
                let mut first: Option<Vec<f32>> = None;
                for k in IntKernel::available() {
                    let mut l = QDense::new(&w, &b, n_in, input);
                    let mut y = vec![f32::NAN; n_out];
                    l.forward(k, &x, &mut y);
                    for o in 0..n_out {
                        let row = &w[o * n_in..(o + 1) * n_in];
                        let exact = f64::from(b[o]) + row.iter().zip(&x).map(|(&a, &v)| f64::from(a) * f64::from(v)).sum::<f64>();
                        let bound = error_bound(row, &x, input) + 1e-5 * (1.0 + exact.abs());
                        assert!((f64::from(y[o]) - exact).abs() <= bound, "{} {input:?} {n_out}×{n_in} row {o}: {} vs {exact}, bound {bound}", k.name(), y[o]);
                    }
                    match &first {
                        None => first = Some(y),
                        Some(f) => assert_eq!(f, &y, "{} {input:?} differs from {}", k.name(), IntKernel::available()[0].name()),
                    }
                }
            }
        }
    }

    #[test]
    fn a_nan_or_infinite_input_makes_every_output_nan_and_zeros_give_the_bias() {
        let mut l = QDense::new(&[0.5, -0.25, 1.0, 2.0], &[0.1, -0.3], 2, Input::Signed);
        let mut y = [0.0; 2];
        l.forward(IntKernel::best(), &[f32::NAN, 1.0], &mut y);
        assert!(y.iter().all(|v| v.is_nan()), "{y:?}");
        l.forward(IntKernel::best(), &[1.0, f32::NEG_INFINITY], &mut y);
        assert!(y.iter().all(|v| v.is_nan()), "{y:?}");
        l.forward(IntKernel::best(), &[0.0, 0.0], &mut y);
        assert_eq!(y, [0.1, -0.3]);
    }
}

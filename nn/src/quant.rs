//! Dense layers with int8 weights for the layers that follow a ReLU, where the input is never
//! negative and so fits u8: y = b + s_w[o] · s_x · Σ q_w[o,i] · q_x[i], with one scale per
//! weight row (s_w = max |w| / 127) and one per input vector (s_x = max x / 255).
//!
//! Why: the deployed actor's 1.23 MB of f32 weights do not stay in a 1.25 MB L2 beside the rest
//! of a process, so each decision streams them from L3 (~20 µs on the 512 × 512 layer); as int8
//! the layer is 0.26 MB. The products are summed in i32, which is exact, so every kernel (VNNI,
//! AVX2, portable) gives the same bits; only the rounding to int8 differs from f32, by at most
//! the bound [`QDense::error_bound`] states.

/// Rows per block: one 512-bit vector of i32 sums, one lane per output row.
const ROWS: usize = 16;
/// Inputs per group: `vpdpbusd` sums four u8 × i8 products into each i32 lane.
const GROUP: usize = 4;
/// Row blocks per panel: the kernels take a panel's blocks together, and its weights are stored
/// so that they read them in order.
const PANEL: usize = 8;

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
    // Panel by panel, in the order the weights are stored (see `QDense::at`).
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
    use super::{GROUP, PANEL, ROWS};
    use std::arch::x86_64::*;

    /// # Safety
    /// The CPU must have AVX-512F and VNNI; the lengths are as [`super::IntKernel::dots`] says.
    #[target_feature(enable = "avx512f,avx512vnni")]
    pub unsafe fn dots_vnni(q: &[i8], x: &[u8], acc: &mut [i32]) {
        let blocks = acc.len() / ROWS;
        let panel = x.len() * ROWS * PANEL;
        for p in 0..blocks.div_ceil(PANEL) {
            let (q, acc) = (&q[p * panel..], &mut acc[p * PANEL * ROWS..]);
            match blocks - p * PANEL {
                k if k >= PANEL => pass::<PANEL>(q, x, acc),
                k => {
                    for j in 0..k {
                        pass_one(q, x, acc, j, k);
                    }
                }
            }
        }
    }

    /// A full panel: eight `vpdpbusd` chains in flight (its latency is five cycles), each
    /// broadcast of x serving eight, the weights read as one stream.
    #[inline]
    #[target_feature(enable = "avx512f,avx512vnni")]
    unsafe fn pass<const K: usize>(q: &[i8], x: &[u8], acc: &mut [i32]) {
        let (qp, xp) = (q.as_ptr(), x.as_ptr());
        let mut s = [_mm512_setzero_si512(); K];
        for g in 0..x.len() / GROUP {
            // Four inputs in every lane; lane r of the weights holds row r's four.
            let xv = _mm512_set1_epi32((xp.add(g * GROUP) as *const i32).read_unaligned());
            let qg = qp.add(g * K * ROWS * GROUP);
            for (k, sk) in s.iter_mut().enumerate() {
                *sk = _mm512_dpbusd_epi32(*sk, xv, _mm512_loadu_si512(qg.add(k * ROWS * GROUP) as *const _));
            }
        }
        for (k, sk) in s.iter().enumerate() {
            _mm512_storeu_si512(acc.as_mut_ptr().add(k * ROWS) as *mut _, *sk);
        }
    }

    /// Block j of a last panel of `k` blocks.
    #[inline]
    #[target_feature(enable = "avx512f,avx512vnni")]
    unsafe fn pass_one(q: &[i8], x: &[u8], acc: &mut [i32], j: usize, k: usize) {
        let (qp, xp) = (q.as_ptr().add(j * ROWS * GROUP), x.as_ptr());
        let mut s = _mm512_setzero_si512();
        for g in 0..x.len() / GROUP {
            let xv = _mm512_set1_epi32((xp.add(g * GROUP) as *const i32).read_unaligned());
            s = _mm512_dpbusd_epi32(s, xv, _mm512_loadu_si512(qp.add(g * k * ROWS * GROUP) as *const _));
        }
        _mm512_storeu_si512(acc.as_mut_ptr().add(j * ROWS) as *mut _, s);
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
    /// (lowest code, highest code, shift to u8, codes per max).
    fn coding(self) -> (f32, f32, f32, f32) {
        match self {
            Input::NonNegative => (0.0, 255.0, 0.0, 255.0),
            Input::Signed => (-127.0, 127.0, 128.0, 127.0),
        }
    }

    /// s_x for an input whose largest value is `max` and largest magnitude `max_abs` (1 when it
    /// is all zero: the codes are then all 0).
    fn scale(self, max: f32, max_abs: f32) -> f32 {
        let m = if self == Input::NonNegative { max } else { max_abs };
        if m > 0.0 {
            m / self.coding().3
        } else {
            1.0
        }
    }
}

/// A dense layer with int8 weights and u8-coded inputs.
#[derive(Debug, Clone)]
pub struct QDense {
    /// Packed for the kernels (see [`QDense::at`]): panels of `PANEL` blocks of `ROWS` rows; in
    /// a panel, the inputs in groups of `GROUP`, in each group the panel's rows, each row's
    /// `GROUP` weights together. Zero past n_in and n_out.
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
                q[Self::at(o, i / GROUP, groups, blocks) + i % GROUP] = c;
                offset[o] += shift * i32::from(c);
            }
        }
        // Padding inputs code 0 whatever the shift, so they add nothing.
        QDense { q, scale, offset, b: b.to_vec(), n_in, input, xq: vec![0; groups * GROUP], acc: vec![0; blocks * ROWS] }
    }

    /// Where row `o`'s weights of input group `g` start, with `groups` groups and `blocks` row
    /// blocks: panel, then group, then the row within the panel.
    fn at(o: usize, g: usize, groups: usize, blocks: usize) -> usize {
        let p = o / (ROWS * PANEL);
        let width = PANEL.min(blocks - p * PANEL) * ROWS;
        p * PANEL * ROWS * groups * GROUP + (g * width + o % (ROWS * PANEL)) * GROUP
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
        let mut m = [0.0f32; 3];
        extremes_and_nan(x, &mut m);
        if !(m[1].is_finite() && m[2] == 0.0) {
            y.fill(f32::NAN);
            return;
        }
        let sx = self.input.scale(m[0], m[1]);
        let (lo, hi, shift, _) = self.input.coding();
        quantize_input(x, 1.0 / sx, lo, hi, shift, &mut self.xq[..self.n_in]);
        kernel.dots(&self.q, &self.xq, &mut self.acc);
        epilogue(&self.acc[..y.len()], &self.offset, &self.scale, &self.b, sx, y);
    }

    /// A bound on |forward(x) − (W·x + b)| for row `w_row` from the two roundings alone (each
    /// quantised weight within s_w/2 of its value, each input within s_x/2):
    /// Σ_i |w_i| s_x/2 + |x_i| s_w/2 + s_w s_x/4, f32 arithmetic aside.
    pub fn error_bound(w_row: &[f32], x: &[f32], input: Input) -> f64 {
        let sx = f64::from(input.scale(x.iter().fold(0.0f32, |m, &v| m.max(v)), x.iter().fold(0.0f32, |m, &v| m.max(v.abs()))));
        let m = w_row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let sw = if m > 0.0 { f64::from(m / 127.0) } else { 1.0 };
        w_row.iter().zip(x).map(|(&w, &v)| f64::from(w).abs() * sx / 2.0 + f64::from(v).abs() * sw / 2.0 + sw * sx / 4.0).sum()
    }
}

crate::simd! {
    /// out = [max(0, max x), max |x|, 1 if any x is NaN else 0], without a branch per element.
    fn extremes_and_nan(x: &[f32], out: &mut [f32; 3]) {
        // Lane-wise, so that the compiler keeps each in a vector (an f32 max reduction it may not
        // reorder otherwise).
        let (mut m, mut a, mut nan) = ([0.0f32; 16], [0.0f32; 16], [false; 16]);
        let chunks = x.chunks_exact(16);
        for &v in chunks.remainder() {
            m[0] = if v > m[0] { v } else { m[0] };
            a[0] = if v.abs() > a[0] { v.abs() } else { a[0] };
            nan[0] |= v.is_nan();
        }
        for c in chunks {
            for k in 0..16 {
                m[k] = if c[k] > m[k] { c[k] } else { m[k] };
                a[k] = if c[k].abs() > a[k] { c[k].abs() } else { a[k] };
                nan[k] |= c[k].is_nan();
            }
        }
        let max = |v: [f32; 16]| v.iter().fold(0.0f32, |a, &b| a.max(b));
        *out = [max(m), max(a), f32::from(u8::from(nan.iter().any(|&n| n)))];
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

    /// Every int8 kernel against the exact f64 sum W·x + b, within the roundings' bound, over
    /// shapes with every kind of padding; and every kernel gives the same bits (i32 sums are exact).
    #[test]
    fn every_int8_kernel_is_within_the_rounding_bound_and_they_agree() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for (n_out, n_in) in [(1, 1), (3, 7), (8, 64), (9, 65), (17, 130), (200, 70), (512, 512), (8, 512)] {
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
                        let bound = QDense::error_bound(row, &x, input) + 1e-5 * (1.0 + exact.abs());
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
    fn a_nan_input_makes_every_output_nan_and_zeros_give_the_bias() {
        let mut l = QDense::new(&[0.5, -0.25, 1.0, 2.0], &[0.1, -0.3], 2, Input::Signed);
        let mut y = [0.0; 2];
        l.forward(IntKernel::best(), &[f32::NAN, 1.0], &mut y);
        assert!(y.iter().all(|v| v.is_nan()), "{y:?}");
        l.forward(IntKernel::best(), &[0.0, 0.0], &mut y);
        assert_eq!(y, [0.1, -0.3]);
    }
}

//! The dense-layer kernel y = W·x + b with the widest SIMD this CPU has, chosen once at run
//! time: AVX-512F, else AVX2 + FMA, else a portable loop the compiler vectorises for baseline
//! x86-64 (SSE2). The binaries are built for any x86-64; only these functions are compiled for
//! the wider instruction sets (`#[target_feature]`), and they are reached only after
//! `is_x86_feature_detected!` said the CPU has them.
//!
//! The weights are packed once ([`Packed`]) in panels of up to 128 rows, each input's column of
//! a panel contiguous: a kernel keeps a panel's sums in registers (one lane per row), broadcasts
//! one input at a time and reads the weights as one stream. Nothing is summed across lanes, so
//! each row's sum runs over the inputs in order, from the bias; the kernels differ from one
//! another only in FMA against multiply-then-add (so in the last bits of the result).

/// Rows per block: one 512-bit vector of f32 (or i32) sums.
pub(crate) const ROWS: usize = 16;
/// Blocks per panel: eight FMA chains in flight hide the FMA latency.
pub(crate) const PANEL: usize = 8;

/// The layout the f32 and the int8 layers store weights in: panels of `PANEL` blocks of `ROWS`
/// rows (the last panel narrower), in a panel column c of all its rows together. Where row o's
/// cell of column c is, with `cols` columns and `blocks` row blocks.
pub(crate) fn panel_cell(o: usize, c: usize, cols: usize, blocks: usize) -> usize {
    let p = o / (ROWS * PANEL);
    p * PANEL * ROWS * cols + c * panel_width(p, blocks) + o % (ROWS * PANEL)
}

/// Rows in panel p of a layer with `blocks` row blocks.
pub(crate) fn panel_width(p: usize, blocks: usize) -> usize {
    PANEL.min(blocks - p * PANEL) * ROWS
}

/// One cache line of f32s. Vectors kept in these start on a line: a 64-byte AVX-512 load then
/// never straddles two lines (from an ordinary 16-byte-aligned `Vec` every one of them did).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Line([f32; 16]);

/// A vector of f32 on cache-line-aligned storage.
#[derive(Debug, Clone, Default)]
pub struct Aligned {
    lines: Vec<Line>,
    len: usize,
}

impl Aligned {
    /// Sets the length; values past the old length are zero.
    pub fn resize(&mut self, len: usize) {
        self.lines.resize(len.div_ceil(16), Line([0.0; 16]));
        self.len = len;
    }

    pub fn as_slice(&self) -> &[f32] {
        // SAFETY: `Line` is repr(C) over [f32; 16], so the lines are `16 × lines.len() ≥ len`
        // contiguous, initialised f32s.
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr() as *const f32, self.len) }
    }

    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        // SAFETY: as in `as_slice`, borrowed mutably.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr() as *mut f32, self.len) }
    }
}

/// A dense layer's weights and bias, packed for the kernels (`panel_cell`, a column per
/// input). Rows are padded to whole blocks with zero weights and bias.
#[derive(Debug, Clone)]
pub struct Packed {
    w: Aligned,
    b: Aligned,
    n_in: usize,
    n_out: usize,
}

impl Packed {
    /// From row-major weights [n_out × n_in] and n_out biases.
    pub fn new(w: &[f32], b: &[f32], n_in: usize) -> Packed {
        let n_out = b.len();
        assert_eq!(w.len(), n_out * n_in, "dense layer: {} weights for {n_out} × {n_in}", w.len());
        let blocks = n_out.div_ceil(ROWS);
        let (mut pw, mut pb) = (Aligned::default(), Aligned::default());
        pw.resize(blocks * ROWS * n_in);
        pb.resize(blocks * ROWS);
        pb.as_mut_slice()[..n_out].copy_from_slice(b);
        let dst = pw.as_mut_slice();
        for (o, row) in w.chunks_exact(n_in.max(1)).enumerate().take(n_out) {
            for (i, &v) in row.iter().enumerate() {
                dst[panel_cell(o, i, n_in, blocks)] = v;
            }
        }
        Packed { w: pw, b: pb, n_in, n_out }
    }

    pub fn n_in(&self) -> usize {
        self.n_in
    }
    pub fn n_out(&self) -> usize {
        self.n_out
    }
    /// The weights back as row-major [n_out × n_in].
    pub fn weights(&self) -> Vec<f32> {
        let (n, blocks, w) = (self.n_in, self.b.len / ROWS, self.w.as_slice());
        let mut out = vec![0.0; self.n_out * n];
        for (o, row) in out.chunks_exact_mut(n.max(1)).enumerate().take(self.n_out) {
            for (i, v) in row.iter_mut().enumerate() {
                *v = w[panel_cell(o, i, n, blocks)];
            }
        }
        out
    }

    pub fn bias(&self) -> &[f32] {
        &self.b.as_slice()[..self.n_out]
    }

    /// The rows a kernel writes: n_out padded to whole blocks.
    pub fn padded_out(&self) -> usize {
        self.b.len
    }

    /// Each panel: (its weights, its biases, its width).
    fn panels(&self) -> impl Iterator<Item = (&[f32], &[f32], usize)> {
        let (w, b, n) = (self.w.as_slice(), self.b.as_slice(), self.n_in);
        let blocks = b.len() / ROWS;
        (0..blocks.div_ceil(PANEL)).map(move |p| {
            let width = panel_width(p, blocks);
            let at = p * PANEL * ROWS;
            (&w[at * n..(at + width) * n], &b[at..at + width], width)
        })
    }
}

/// Which instruction set a kernel uses; only constructed for sets the CPU has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2Fma,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// A dense-layer kernel that this CPU can run (the private field keeps one from being made for
/// an instruction set the CPU lacks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kernel(Isa);

impl Kernel {
    /// The fastest kernel this CPU runs.
    pub fn best() -> Kernel {
        *Self::available().last().expect("the portable kernel is always there")
    }

    /// Every kernel this CPU runs, the portable one first, the fastest last.
    pub fn available() -> Vec<Kernel> {
        #[allow(unused_mut)]
        let mut out = vec![Kernel(Isa::Portable)];
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                out.push(Kernel(Isa::Avx2Fma));
            }
            if is_x86_feature_detected!("avx512f") {
                out.push(Kernel(Isa::Avx512));
            }
        }
        out
    }

    pub fn name(self) -> &'static str {
        match self.0 {
            Isa::Portable => "portable",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2Fma => "avx2+fma",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => "avx512f",
        }
    }

    /// y = W·x + b for x of `layer.n_in()` values; y has [`Packed::padded_out`] rows (those past
    /// n_out come out 0).
    pub fn dense(self, layer: &Packed, x: &[f32], y: &mut [f32]) {
        assert!(x.len() == layer.n_in && y.len() == layer.padded_out(), "dense: {} inputs, {} outputs for {} × {}", x.len(), y.len(), layer.n_out, layer.n_in);
        let mut at = 0;
        for (w, b, width) in layer.panels() {
            let y = &mut y[at..at + width];
            match self.0 {
                Isa::Portable => panel_portable(w, b, x, y),
                // SAFETY: a Kernel with this Isa exists only once `available` detected the features.
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2Fma => unsafe { panel_avx2(w, b, x, y) },
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => unsafe { x86::panel_avx512(w, b, x, y) },
            }
            at += width;
        }
    }
}

/// One panel: y = b, then y += w_i · x_i for each input in order (w_i the panel's column i).
#[inline(always)]
fn panel_portable(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
    y.copy_from_slice(b);
    for (col, &xi) in w.chunks_exact(y.len()).zip(x) {
        for (yr, &wr) in y.iter_mut().zip(col) {
            *yr += wr * xi;
        }
    }
}

/// As [`panel_portable`] with FMAs, compiled for AVX2 (the compiler vectorises it across rows).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn panel_avx2(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
    y.copy_from_slice(b);
    for (col, &xi) in w.chunks_exact(y.len()).zip(x) {
        for (yr, &wr) in y.iter_mut().zip(col) {
            *yr = wr.mul_add(xi, *yr);
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{PANEL, ROWS};
    use std::arch::x86_64::*;

    /// # Safety
    /// The CPU must have AVX-512F; `y.len()` (the panel's width) is a multiple of 16, `b` has
    /// as many values and `w` that many per input (checked by the caller's construction).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn panel_avx512(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
        let width = y.len();
        if width == PANEL * ROWS {
            blocks::<PANEL>(w, b, x, y, 0, width);
        } else {
            for j in 0..width / ROWS {
                blocks::<1>(w, b, x, y, j * ROWS, width);
            }
        }
    }

    /// K blocks from row `r0` of a panel `width` rows wide: the sums stay in K registers.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn blocks<const K: usize>(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32], r0: usize, width: usize) {
        debug_assert!(w.len() == width * x.len() && r0 + K * ROWS <= width);
        let wp = w.as_ptr().add(r0);
        let mut acc = [_mm512_setzero_ps(); K];
        for (k, a) in acc.iter_mut().enumerate() {
            *a = _mm512_loadu_ps(b.as_ptr().add(r0 + k * ROWS));
        }
        for (i, &xi) in x.iter().enumerate() {
            let xv = _mm512_set1_ps(xi);
            let col = wp.add(i * width);
            for (k, a) in acc.iter_mut().enumerate() {
                *a = _mm512_fmadd_ps(_mm512_loadu_ps(col.add(k * ROWS)), xv, *a);
            }
        }
        for (k, a) in acc.iter().enumerate() {
            _mm512_storeu_ps(y.as_mut_ptr().add(r0 + k * ROWS), *a);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Every kernel against the sum written out in f64, over shapes that exercise full panels,
    /// a narrower last panel and rows not a multiple of 16.
    #[test]
    fn every_kernel_matches_the_f64_sum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (n_out, n_in) in [(1, 1), (3, 7), (8, 16), (12, 66), (9, 17), (17, 33), (64, 80), (8, 512), (200, 70), (512, 80)] {
            let w: Vec<f32> = (0..n_out * n_in).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let b: Vec<f32> = (0..n_out).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let x: Vec<f32> = (0..n_in).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let packed = Packed::new(&w, &b, n_in);
            assert!(packed.weights() == w && packed.bias() == b, "{n_out}×{n_in}: packing does not give the weights back");
            for k in Kernel::available() {
                let mut y = vec![f32::NAN; packed.padded_out()];
                k.dense(&packed, &x, &mut y);
                assert!(y[n_out..].iter().all(|&v| v == 0.0), "{} {n_out}×{n_in}: padding rows {:?}", k.name(), &y[n_out..]);
                for o in 0..n_out {
                    let want: f64 = f64::from(b[o]) + (0..n_in).map(|i| f64::from(w[o * n_in + i]) * f64::from(x[i])).sum::<f64>();
                    // f32 rounding of n_in products and sums, each below 1 in size.
                    let tol = 1e-6 * (n_in as f64 + 1.0);
                    assert!((f64::from(y[o]) - want).abs() < tol, "{} {n_out}×{n_in} row {o}: {} vs {want}", k.name(), y[o]);
                }
            }
        }
    }
}

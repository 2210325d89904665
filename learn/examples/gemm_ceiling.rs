//! What an fp32 GEMM at the SAC update's main shape (64 × 512 × 512, Y = X·Wᵀ + b) gets on this
//! core, MKL (through libtorch) beside an AVX-512 kernel that packs nothing (dot products along
//! the contiguous rows of X and W, 2 rows × 8 outputs a tile), with one weight in cache and with
//! twelve in rotation as an update reads them. If the unpacked kernel is no faster with cold
//! weights, MKL's packing is not what the update loses: the weights' trip from beyond L2 is.
//!
//! `cargo run --release -p sa2co-learn --example gemm_ceiling` (docs: performance). Needs AVX-512F.
use std::time::Instant;
use tch::{Device, Kind, Tensor};

const M: usize = 64;
const N: usize = 512;
const K: usize = 512;

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    #[inline(always)]
    unsafe fn pairs(x: __m512, y: __m512) -> __m512 {
        _mm512_add_ps(_mm512_unpacklo_ps(x, y), _mm512_unpackhi_ps(x, y))
    }

    #[inline(always)]
    unsafe fn quads(x: __m512, y: __m512) -> __m512 {
        let (x, y) = (_mm512_castps_pd(x), _mm512_castps_pd(y));
        _mm512_add_ps(_mm512_castpd_ps(_mm512_unpacklo_pd(x, y)), _mm512_castpd_ps(_mm512_unpackhi_pd(x, y)))
    }

    /// Lane j of the result: the sum of the lanes of a[j].
    #[inline(always)]
    unsafe fn sums(a: [__m512; 16]) -> __m512 {
        let q0 = quads(pairs(a[0], a[1]), pairs(a[2], a[3]));
        let q1 = quads(pairs(a[4], a[5]), pairs(a[6], a[7]));
        let q2 = quads(pairs(a[8], a[9]), pairs(a[10], a[11]));
        let q3 = quads(pairs(a[12], a[13]), pairs(a[14], a[15]));
        let s01 = _mm512_add_ps(_mm512_shuffle_f32x4::<0b01_00_01_00>(q0, q1), _mm512_shuffle_f32x4::<0b11_10_11_10>(q0, q1));
        let s23 = _mm512_add_ps(_mm512_shuffle_f32x4::<0b01_00_01_00>(q2, q3), _mm512_shuffle_f32x4::<0b11_10_11_10>(q2, q3));
        _mm512_add_ps(_mm512_shuffle_f32x4::<0b10_00_10_00>(s01, s23), _mm512_shuffle_f32x4::<0b11_01_11_01>(s01, s23))
    }

    /// y = x·wᵀ + b, x: M × K, w: N × K, both row-major; M even, N a multiple of 8, K of 16.
    #[target_feature(enable = "avx512f,avx512dq")]
    pub unsafe fn forward(x: &[f32], w: &[f32], b: &[f32], y: &mut [f32], (m, n, k): (usize, usize, usize)) {
        for n0 in (0..n).step_by(8) {
            let wp = w.as_ptr().add(n0 * k);
            let bias = _mm256_loadu_ps(b.as_ptr().add(n0));
            let bias = _mm512_insertf32x8::<1>(_mm512_castps256_ps512(bias), bias);
            for i0 in (0..m).step_by(2) {
                let xp = x.as_ptr().add(i0 * k);
                let mut acc = [_mm512_setzero_ps(); 16];
                for kk in (0..k).step_by(16) {
                    let (x0, x1) = (_mm512_loadu_ps(xp.add(kk)), _mm512_loadu_ps(xp.add(k + kk)));
                    for c in 0..8 {
                        let wv = _mm512_loadu_ps(wp.add(c * k + kk));
                        acc[c] = _mm512_fmadd_ps(x0, wv, acc[c]);
                        acc[8 + c] = _mm512_fmadd_ps(x1, wv, acc[8 + c]);
                    }
                }
                let s = _mm512_add_ps(sums(acc), bias);
                _mm256_storeu_ps(y.as_mut_ptr().add(i0 * n + n0), _mm512_castps512_ps256(s));
                _mm256_storeu_ps(y.as_mut_ptr().add((i0 + 1) * n + n0), _mm512_extractf32x8_ps::<1>(s));
            }
        }
    }
}

fn main() {
    #[cfg(target_arch = "x86_64")]
    if !(is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512dq")) {
        eprintln!("gemm_ceiling: this CPU has no AVX-512F/DQ; nothing to compare");
        return;
    }
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let f = |d: &[usize]| Tensor::randn(d.iter().map(|&v| v as i64).collect::<Vec<_>>(), (Kind::Float, Device::Cpu));
    let ws: Vec<Tensor> = (0..12).map(|_| f(&[N, K])).collect();
    let wts: Vec<Tensor> = ws.iter().map(|w| w.transpose(0, 1)).collect();
    let (x, b, out) = (f(&[M, K]), f(&[N]), Tensor::zeros([M as i64, N as i64], (Kind::Float, Device::Cpu)));
    // libtorch's storage is 64-byte aligned, so no AVX-512 load straddles two cache lines (from
    // a `Vec`'s 16-byte alignment every one would).
    // SAFETY: contiguous f32 CPU tensors that outlive the slices and that nothing writes meanwhile.
    let view = |t: &Tensor| unsafe { std::slice::from_raw_parts(t.data_ptr() as *const f32, t.numel()) };
    let (xs, bs) = (view(&x), view(&b));
    let wv: Vec<&[f32]> = ws.iter().map(view).collect();
    let mut y = vec![0f32; M * N];
    // SAFETY: AVX-512F/DQ detected above; the slices have the shapes `forward` asks for.
    let hand = |w: &[f32], y: &mut [f32]| unsafe { avx512::forward(xs, w, bs, y, (M, N, K)) };
    hand(wv[0], &mut y);
    let _ = b.addmm_out(&out, &x, &wts[0]);
    let diff = y.iter().zip(view(&out)).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    println!("64 x 512 x 512, one thread; the two agree to {diff:.1e}");
    let gflops = |s: f64| 2.0 * (M * N * K) as f64 / s / 1e9;
    for weights in [1, 12] {
        for round in 0..3 {
            let reps = 2000;
            let t = Instant::now();
            for r in 0..reps {
                let _ = b.addmm_out(&out, &x, &wts[r % weights]);
            }
            let mkl = t.elapsed().as_secs_f64() / reps as f64;
            let t = Instant::now();
            for r in 0..reps {
                hand(wv[r % weights], &mut y);
            }
            let unpacked = t.elapsed().as_secs_f64() / reps as f64;
            println!("{weights:>2} weight(s), round {round}: MKL {:.0} GFLOP/s, unpacked AVX-512 {:.0} GFLOP/s", gflops(mkl), gflops(unpacked));
        }
    }
}

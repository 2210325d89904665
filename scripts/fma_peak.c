/* The core's fp32 FMA peak as code sees it (the clock it really runs at, boost included): ten
   independent chains of FMAs, all in registers, timed in the thread's CPU time. 16-wide when built
   with -mavx512f (the CPU has it), else 8-wide AVX2.
   Built and run by scripts/bench-floor.py: cc -O2 -mavx2 -mfma [-mavx512f]. */
#include <immintrin.h>
#include <stdio.h>
#include <time.h>

#ifdef __AVX512F__
typedef __m512 V;
#define W 16
#define SET _mm512_set1_ps
#define FMA _mm512_fmadd_ps
#define ADD _mm512_add_ps
#define STORE _mm512_storeu_ps
#else
typedef __m256 V;
#define W 8
#define SET _mm256_set1_ps
#define FMA _mm256_fmadd_ps
#define ADD _mm256_add_ps
#define STORE _mm256_storeu_ps
#endif

static double cpu_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

int main(void) {
    const V b = SET(0.999f), c = SET(0.001f);
    V a0 = SET(0.1f), a1 = a0, a2 = a0, a3 = a0, a4 = a0, a5 = a0, a6 = a0, a7 = a0, a8 = a0, a9 = a0;
    const long n = 200000000;
    double t = cpu_s();
    for (long k = 0; k < n; k++) {
        a0 = FMA(a0, b, c); a1 = FMA(a1, b, c); a2 = FMA(a2, b, c); a3 = FMA(a3, b, c);
        a4 = FMA(a4, b, c); a5 = FMA(a5, b, c); a6 = FMA(a6, b, c); a7 = FMA(a7, b, c);
        a8 = FMA(a8, b, c); a9 = FMA(a9, b, c);
    }
    double dt = cpu_s() - t;
    V s = ADD(ADD(ADD(a0, a1), ADD(a2, a3)), ADD(ADD(a4, a5), ADD(ADD(a6, a7), ADD(a8, a9))));
    float out[W];
    STORE(out, s);
    /* Printing the sum keeps the chains alive. */
    printf("%.1f %d %f\n", n * 10.0 * W * 2 / dt / 1e9, W, out[0]);
    return 0;
}

#!/usr/bin/env python3
"""What this CPU allows one SAC update and the deployed actor, whatever the code around them.

Counts the multiply-adds of one update of learn/src/sac.rs (Table II sizes, the ieee33
observation; the critics frozen during the actor's step, as sac.rs does), measures single-thread
fp32 GEMM throughput at the update's shapes (libtorch's MKL and numpy's OpenBLAS, thread CPU time,
so other jobs' preemption is left out), and the time to stream the actor's weights once (a GEMV of
its 512 x 512 layer). The update cannot be faster than its GEMMs at the best measured throughput,
nor the actor faster than one pass over its weights: those are the floors printed."""
import os, re, subprocess, tempfile, time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np
import torch

torch.set_num_threads(1)
OBS, ACT, H, B = 80, 4, 512, 64


def cpu():
    text = open("/proc/cpuinfo").read()
    name = re.search(r"model name\s*:\s*(.*)", text).group(1)
    mhz = float(re.search(r"cpu MHz\s*:\s*(.*)", text).group(1))
    flags = set(re.search(r"flags\s*:\s*(.*)", text).group(1).split())
    simd = [f for f in ("avx2", "fma", "f16c", "avx512f", "avx512_bf16", "amx_bf16") if f in flags]
    return name, mhz, simd


def measured_peak(simd):
    """GFLOP/s and vector width of scripts/fma_peak.c (AVX-512F where the CPU has it, else
    AVX2+FMA; in registers), or None without a C compiler."""
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fma_peak.c")
    exe = os.path.join(tempfile.mkdtemp(), "fma_peak")
    try:
        wide = ["-mavx512f"] if "avx512f" in simd else []
        subprocess.run(["cc", "-O2", "-mavx2", "-mfma", *wide, "-o", exe, src], check=True, capture_output=True)
        out = subprocess.run([exe], check=True, capture_output=True, text=True).stdout.split()
        return float(out[0]), int(out[1])
    except (OSError, subprocess.CalledProcessError):
        return None


def layers(i, o):
    return [(i, H), (H, H), (H, o)]


def update_macs():
    """Multiply-adds per sample: forwards, weight gradients (dW) and input gradients (dX)."""
    fwd = lambda net: sum(a * b for a, b in net)
    dx_hidden = lambda net: sum(a * b for a, b in net[1:])  # no dX into the input layer
    actor, critic = layers(OBS, 2 * ACT), layers(OBS + ACT, 1)
    target = fwd(actor) + 2 * fwd(critic)
    critics = 2 * (fwd(critic) + fwd(critic) + dx_hidden(critic))
    # Actor step: critics frozen (dX only, into the action columns too), actor dW and dX.
    actor_step = fwd(actor) + 2 * fwd(critic) + 2 * fwd(critic) + fwd(actor) + dx_hidden(actor)
    return target + critics + actor_step


def thread_time(f, n):
    for _ in range(5):
        f()
    t = time.thread_time()
    for _ in range(n):
        f()
    return (time.thread_time() - t) / n


def main():
    name, mhz, simd = cpu()
    print(f"CPU: {name}, {mhz:.0f} MHz by /proc/cpuinfo, {' '.join(simd)}")
    measured = measured_peak(simd) if "fma" in simd else None
    if measured is None:
        peak = mhz * 1e6 * (16 if "avx512f" in simd else 8) * 2 * 2 / 1e9  # two FMA pipes, two flops an FMA
        print(f"  fp32 FMA peak, one core, from the nominal clock: {peak:.1f} GFLOP/s")
    else:
        peak, width = measured
        isa = "AVX-512F" if width == 16 else "AVX2"
        print(f"  fp32 FMA peak, one core, measured (scripts/fma_peak.c, {isa}, in registers): {peak:.1f} GFLOP/s")
    best = 0.0
    for m, k, n in [(B, H, H), (H, B, H), (B, OBS + ACT, H)]:
        a, b = np.random.rand(m, k).astype(np.float32), np.random.rand(k, n).astype(np.float32)
        ta, tb = torch.from_numpy(a), torch.from_numpy(b)
        flop = 2 * m * k * n
        r = [flop / thread_time(f, 200) / 1e9 for f in (lambda: ta @ tb, lambda: a @ b)]
        best = max(best, *r)
        print(f"  sgemm {m}x{k}x{n}: MKL (torch) {r[0]:.1f}, OpenBLAS (numpy) {r[1]:.1f} GFLOP/s")
    flop = 2 * B * update_macs()
    print(f"one update: {flop / 1e6:.0f} MFLOP of GEMMs")
    for what, rate in (("the FMA peak", peak), ("the best measured sgemm", best)):
        ms = flop / (rate * 1e9) * 1e3
        print(f"  at {what} ({rate:.1f} GFLOP/s): {ms:.2f} ms -> at most {1e3 / ms:.0f} updates (steps) a second")
    w, x = np.random.rand(H, H).astype(np.float32), np.random.rand(H).astype(np.float32)
    tw, tx = torch.from_numpy(w), torch.from_numpy(x)
    gemv = min(thread_time(lambda: w @ x, 20000), thread_time(lambda: tw @ tx, 20000))
    actor_bytes = 4 * sum(a * b for a, b in layers(OBS, 2 * ACT))
    gbs = 4 * H * H / gemv / 1e9
    print(f"GEMV {H}x{H} (1 MB of fp32 weights, call overhead included): {gemv * 1e6:.1f} us = {gbs:.0f} GB/s;"
          f" the actor's {actor_bytes / 1e6:.2f} MB at that rate: {actor_bytes / (gbs * 1e9) * 1e6:.1f} us")


if __name__ == "__main__":
    main()

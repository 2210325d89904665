#!/usr/bin/env python3
"""The SAC update of learn/src/sac.rs written in PyTorch (CleanRL style): twin critics, targets,
tanh-Gaussian actor, automatic temperature, AdamW, batch 64, two hidden layers of 512, the ieee33
observation size. Prints the median time of one update over many, on the given thread count: wall
clock, and the CPU time of this thread (what is left when other jobs share the core).

`--profile` prints libtorch's operator profile of the same update instead (torch.profiler)."""
import statistics, sys, time
import torch, torch.nn as nn, torch.nn.functional as F

args = [a for a in sys.argv[1:] if a != "--profile"]
threads = int(args[0]) if args else 1
torch.set_num_threads(threads)
torch.manual_seed(0)
OBS, ACT, H, B = 80, 4, 512, 64

def mlp(i, o):
    return nn.Sequential(nn.Linear(i, H), nn.ReLU(), nn.Linear(H, H), nn.ReLU(), nn.Linear(H, o))

actor, q1, q2 = mlp(OBS, 2 * ACT), mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
q1t, q2t = mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
q1t.load_state_dict(q1.state_dict()); q2t.load_state_dict(q2.state_dict())
log_alpha = torch.zeros(1, requires_grad=True)
opt_a = torch.optim.AdamW(actor.parameters(), lr=2e-4, weight_decay=1e-2)
opt_q = torch.optim.AdamW(list(q1.parameters()) + list(q2.parameters()), lr=2e-4, weight_decay=1e-2)
opt_al = torch.optim.Adam([log_alpha], lr=2e-4)

def sample(o):
    mean, log_std = actor(o).chunk(2, -1)
    log_std = log_std.clamp(-5, 2)
    std = log_std.exp()
    u = mean + std * torch.randn_like(mean)
    a = torch.tanh(u)
    logp = (-0.5 * ((u - mean) / std) ** 2 - log_std - 0.9189385332).sum(-1, keepdim=True)
    return a, logp - torch.log(1 - a * a + 1e-6).sum(-1, keepdim=True)

obs, act = torch.rand(B, OBS), torch.rand(B, ACT) * 2 - 1
rew, nxt, done, w = torch.rand(B, 1), torch.rand(B, OBS), torch.zeros(B, 1), torch.ones(B, 1)

def update():
    alpha = log_alpha.exp().detach()
    with torch.no_grad():
        a2, lp2 = sample(nxt)
        x2 = torch.cat([nxt, a2], -1)
        target = rew + 0.99 * (1 - done) * (torch.min(q1t(x2), q2t(x2)) - alpha * lp2)
    x = torch.cat([obs, act], -1)
    v1, v2 = q1(x), q2(x)
    td = (v1 - target).detach().abs()
    lq = 0.5 * ((w * (v1 - target) ** 2).mean() + (w * (v2 - target) ** 2).mean())
    opt_q.zero_grad(); lq.backward(); opt_q.step()
    a, lp = sample(obs)
    xa = torch.cat([obs, a], -1)
    la = (w * (alpha * lp - torch.min(q1(xa), q2(xa)))).mean()
    opt_a.zero_grad(); la.backward(); opt_a.step()
    lal = -(log_alpha * (lp.detach() - ACT)).mean()
    opt_al.zero_grad(); lal.backward(); opt_al.step()
    with torch.no_grad():
        for net, tgt in ((q1, q1t), (q2, q2t)):
            for p, pt in zip(net.parameters(), tgt.parameters()):
                pt.mul_(0.99).add_(0.01 * p)
    return td.tolist()

for _ in range(20):
    update()
if "--profile" in sys.argv:
    from torch.profiler import profile, ProfilerActivity
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(50):
            update()
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15))
    sys.exit()
wall, cpu = [], []
for _ in range(200):
    t0, c0 = time.perf_counter(), time.thread_time()
    update()
    wall.append(time.perf_counter() - t0)
    cpu.append(time.thread_time() - c0)
med, cmed = statistics.median(wall), statistics.median(cpu)
print(f"pytorch_sac_update/b64_h512 threads={threads}: median {med * 1e3:.2f} ms wall ({1 / med:.1f} updates/s), {cmed * 1e3:.2f} ms thread CPU time")

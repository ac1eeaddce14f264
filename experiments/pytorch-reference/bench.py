#!/usr/bin/env python3
"""PyTorch timing baseline for the trainer's per-env-step learner work (SPEC §5-§7).

This is NOT the authors' code (their own learner is timed by authors_bench.py next to this file).
It is a plain PyTorch implementation of the same computation, written from
docs/SPEC.md for one purpose: to time, on this machine and in the same session as
`host-trainer bench`, what a straightforward PyTorch version of the reference work costs, on the
CPU or (`--device cuda`) on a GPU. Where a choice exists it takes the faster one, so the
baseline favours PyTorch:
  * the ensemble is one batched computation (torch.baddbmm over [E, rows, width]);
  * the critics are frozen (requires_grad False) during the actor loss, so no critic weight
    gradients are computed there;
  * soft target updates use torch._foreach ops.

Work per env step, as in the spec:
  masac:  G gradient steps (6 critic + 3 actor + 3 alpha updates on 256-row batches, targets);
  mambpo: one rollout of M = 2000*G rows through all 10 members (the reference work, every member
          on every row, one kept per row), G gradient steps on 231 model + 25 real rows, and the
          model training amortised (500 AMSGrad steps x 512 rows every 250 env steps).

Usage (torch in a venv: `python3 -m venv .venv-torch && .venv-torch/bin/pip install torch numpy`):
  python3 experiments/pytorch-reference/bench.py --algo masac --scenario spread --grad-steps 1 \
      --threads 2 --json results/pytorch/masac_spread_g1_t2.json
  python3 experiments/pytorch-reference/bench.py --algo mambpo --scenario tag --grad-steps 10 \
      --threads 2 --json results/pytorch/mambpo_tag_g10_t2.json
  python3 experiments/pytorch-reference/bench.py --algo mambpo --scenario tag --grad-steps 10 \
      --device cuda --json results/pytorch/mambpo_tag_g10_cuda.json

With --device cuda every tensor lives on the GPU and each timed region ends with
torch.cuda.synchronize(), so the figures are wall time of finished GPU work.
"""
import argparse
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

N_AGENTS, ACT = 3, 2
DIMS = {"spread": 18, "tag": 16}  # obs per agent (SPEC §11)
DEV = torch.device("cpu")  # set from --device in main()


class Actor(nn.Module):
    def __init__(self, obs):
        super().__init__()
        self.l1, self.l2 = nn.Linear(obs, 128), nn.Linear(128, 128)
        self.mu, self.rho = nn.Linear(128, ACT), nn.Linear(128, ACT)

    def sample(self, o):
        h = F.relu(self.l2(F.relu(self.l1(o))))
        mu, log_std = self.mu(h), self.rho(h).clamp(-20.0, 2.0)
        std = log_std.exp()
        eps = torch.randn_like(mu)
        u = mu + std * eps
        logp = (-0.5 * eps * eps - log_std - 0.5 * math.log(2 * math.pi)).sum(1)
        logp = logp - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(1)
        return torch.tanh(u), logp


def critic(inp):
    return nn.Sequential(nn.Linear(inp, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(),
                         nn.Linear(256, 1))


class Agent:
    def __init__(self, obs, joint):
        self.actor, self.actor_t = Actor(obs), Actor(obs)
        self.actor_t.load_state_dict(self.actor.state_dict())
        self.q = [critic(joint), critic(joint)]
        self.qt = [critic(joint), critic(joint)]
        for q, qt in zip(self.q, self.qt):
            qt.load_state_dict(q.state_dict())
        for net in [self.actor, self.actor_t, *self.q, *self.qt]:
            net.to(DEV)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=3e-3, weight_decay=1e-4)
        self.q_opt = [torch.optim.Adam(q.parameters(), lr=3e-3) for q in self.q]
        self.log_alpha = torch.zeros(1, requires_grad=True, device=DEV)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=3e-3)


class Ensemble(nn.Module):
    """E members of 4 x (Linear 200 + LeakyReLU 0.01) and the four heads, as batched weights."""

    def __init__(self, E, inp, d_o, width=200):
        super().__init__()
        sizes = [inp, width, width, width, width]
        self.w = nn.ParameterList()
        self.b = nn.ParameterList()
        for i, o in zip(sizes[:-1], sizes[1:]):
            self._layer(E, i, o)
        self._layer(E, width, 2 * d_o + 2)  # Δ-mean | obs log-var | reward | reward log-var
        self.d_o = d_o

    def _layer(self, E, i, o):
        bound = 1 / math.sqrt(i)
        self.w.append(nn.Parameter(torch.empty(E, i, o).uniform_(-bound, bound)))
        self.b.append(nn.Parameter(torch.empty(E, 1, o).uniform_(-bound, bound)))

    def forward(self, x):  # x: [E, rows, inp]
        for w, b in list(zip(self.w, self.b))[:-1]:
            x = F.leaky_relu(torch.baddbmm(b, x, w), 0.01)
        out = torch.baddbmm(self.b[-1], x, self.w[-1])
        d = self.d_o
        mean = torch.cat([out[..., :d], out[..., 2 * d:2 * d + 1]], -1)
        lv = torch.cat([out[..., d:2 * d], out[..., 2 * d + 1:]], -1)
        lv = -2.0 - F.softplus(-2.0 - lv)
        lv = -5.0 + F.softplus(lv + 5.0)
        return mean, lv


class Work:
    def __init__(self, args):
        torch.manual_seed(args.seed)
        self.args = args
        self.obs = DIMS[args.scenario]
        self.d_o, self.d_a = N_AGENTS * self.obs, N_AGENTS * ACT
        joint = self.d_o + self.d_a
        self.agents = [Agent(self.obs, joint) for _ in range(N_AGENTS)]
        n = 100_000
        self.env = dict(o=torch.randn(n, self.d_o, device=DEV),
                        a=torch.rand(n, self.d_a, device=DEV) * 2 - 1,
                        r=torch.randn(n, device=DEV), o2=torch.randn(n, self.d_o, device=DEV),
                        d=torch.zeros(n, device=DEV))
        self.model_buf = None
        if args.algo == "mambpo":
            self.model = Ensemble(10, joint, self.d_o).to(DEV)
            self.model_opt = torch.optim.Adam(self.model.parameters(), lr=0.01, weight_decay=1e-3,
                                              amsgrad=True)

    def batch(self):
        if self.model_buf is None:
            idx = torch.randint(0, 100_000, (256,), device=DEV)
            return {k: v[idx] for k, v in self.env.items()}
        m = self.model_buf
        mi = torch.randint(0, m["o"].shape[0], (231,), device=DEV)
        ri = torch.randint(0, 100_000, (25,), device=DEV)
        return {k: torch.cat([m[k][mi], self.env[k][ri]]) for k in m}

    def own(self, o, j):
        return o[:, j * self.obs:(j + 1) * self.obs]

    def grad_step(self):
        gamma, tau = 0.95, 0.01
        for i, ag in enumerate(self.agents):
            b = self.batch()
            with torch.no_grad():
                acts, logps = zip(*(self.agents[j].actor_t.sample(self.own(b["o2"], j))
                                    for j in range(N_AGENTS)))
                x2 = torch.cat([b["o2"], *acts], 1)
                qn = torch.min(ag.qt[0](x2), ag.qt[1](x2)).squeeze(1)
                y = b["r"] + gamma * (1 - b["d"]) * (qn - ag.log_alpha.exp() * logps[i])
            x = torch.cat([b["o"], b["a"]], 1)
            for q, opt in zip(ag.q, ag.q_opt):
                loss = ((q(x).squeeze(1) - y) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        last = None
        for i, ag in enumerate(self.agents):
            b = self.batch()
            last = b
            a_i, logp = ag.actor.sample(self.own(b["o"], i))
            a = b["a"].clone()
            a = torch.cat([a[:, :i * ACT], a_i, a[:, (i + 1) * ACT:]], 1)
            x = torch.cat([b["o"], a], 1)
            for q in ag.q:
                q.requires_grad_(False)
            q = torch.min(ag.q[0](x), ag.q[1](x)).squeeze(1)
            loss = (ag.log_alpha.exp().detach() * logp - q).mean()
            ag.actor_opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(ag.actor.parameters(), 0.5)
            ag.actor_opt.step()
            for q in ag.q:
                q.requires_grad_(True)
        for i, ag in enumerate(self.agents):
            with torch.no_grad():
                _, logp = ag.actor.sample(self.own(last["o"], i))
            loss = -(ag.log_alpha * (logp - 2.0).mean()).sum()
            ag.alpha_opt.zero_grad()
            loss.backward()
            ag.alpha_opt.step()
        with torch.no_grad():
            for ag in self.agents:
                pairs = [(ag.actor_t, ag.actor)] + list(zip(ag.qt, ag.q))
                for t, s in pairs:
                    tp, sp = list(t.parameters()), list(s.parameters())
                    torch._foreach_mul_(tp, 1 - tau)
                    torch._foreach_add_(tp, sp, alpha=tau)

    def rollout(self, m):
        with torch.no_grad():
            idx = torch.randint(0, 100_000, (m,), device=DEV)
            o = self.env["o"][idx]
            acts = [self.agents[j].actor.sample(self.own(o, j))[0] for j in range(N_AGENTS)]
            a = torch.cat(acts, 1)
            x = torch.cat([o, a], 1)
            mean, lv = self.model(x.unsqueeze(0).expand(10, -1, -1))
            sample = mean + torch.randn_like(mean) * (0.5 * lv).exp()
            member = torch.randint(0, 10, (m,), device=DEV)
            kept = sample[member, torch.arange(m, device=DEV)]
            self.model_buf = dict(o=o, a=a, r=kept[:, -1], o2=o + kept[:, :-1],
                                  d=torch.zeros(m, device=DEV))

    def model_train_step(self):
        idx = torch.randint(0, 100_000, (512,), device=DEV)
        x = torch.cat([self.env["o"][idx], self.env["a"][idx]], 1)
        y = torch.cat([self.env["o2"][idx] - self.env["o"][idx], self.env["r"][idx, None]], 1)
        mean, lv = self.model(x.unsqueeze(0).expand(10, -1, -1))
        loss = ((mean - y) ** 2 * (-lv).exp()).mean((1, 2)).sum() + lv.mean((1, 2)).sum()
        self.model_opt.zero_grad()
        loss.backward()
        self.model_opt.step()


def sync():
    if DEV.type == "cuda":
        torch.cuda.synchronize()


def timed(f):
    sync()
    t0, c0 = time.perf_counter(), time.process_time()
    f()
    sync()
    return time.perf_counter() - t0, time.process_time() - c0


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=["masac", "mambpo"], default="masac")
    p.add_argument("--scenario", choices=list(DIMS), default="spread")
    p.add_argument("--grad-steps", type=int, default=1)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--env-steps", type=int, default=20, help="env steps per repeat")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--model-steps", type=int, default=20, help="model steps timed per repeat")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="cpu or cuda (a GPU; --threads then only "
                   "sets the host threads)")
    p.add_argument("--json")
    args = p.parse_args()
    global DEV
    DEV = torch.device(args.device)
    if DEV.type == "cuda" and not torch.cuda.is_available():
        sys.exit("--device cuda: this torch build sees no CUDA device")
    torch.set_num_threads(args.threads)
    w = Work(args)
    g = args.grad_steps
    m = 2000 * g

    def env_step():
        if args.algo == "mambpo":
            w.rollout(m)
        for _ in range(g):
            w.grad_step()

    for _ in range(2):  # warm-up (allocator, kernels)
        env_step()
        if args.algo == "mambpo":
            w.model_train_step()
    repeats = []
    for _ in range(args.repeats):
        roll = [timed(lambda: w.rollout(m)) for _ in range(args.env_steps)] \
            if args.algo == "mambpo" else []
        grad = [timed(lambda: [w.grad_step() for _ in range(g)]) for _ in range(args.env_steps)]
        model = [timed(w.model_train_step) for _ in range(args.model_steps)] \
            if args.algo == "mambpo" else []
        mean = lambda xs, k: statistics.fmean(x[k] for x in xs) if xs else 0.0
        amort = 500 / 250  # model steps per env step
        r = {
            "rollout_ms": 1e3 * mean(roll, 0),
            "grad_steps_ms": 1e3 * mean(grad, 0),
            "model_training_ms": 1e3 * mean(model, 0) * amort,
            "cpu_ms": 1e3 * (mean(roll, 1) + mean(grad, 1) + mean(model, 1) * amort),
        }
        r["wall_ms"] = r["rollout_ms"] + r["grad_steps_ms"] + r["model_training_ms"]
        repeats.append(r)
        print(f"  repeat: {r['wall_ms']:.1f} ms/env step wall (rollout {r['rollout_ms']:.1f}, "
              f"grad steps {r['grad_steps_ms']:.1f}, model {r['model_training_ms']:.1f}), "
              f"CPU {r['cpu_ms']:.1f} ms", flush=True)
    med = {k: statistics.median(r[k] for r in repeats) for k in repeats[0]}
    print(f"pytorch {torch.__version__} {args.algo} {args.scenario} G={g} threads={args.threads} "
          f"device={args.device}: "
          f"{med['wall_ms']:.1f} ms/env step (median of {args.repeats})")
    if args.json:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True,
                                text=True).stdout.strip()
        doc = dict(command=" ".join([sys.executable] + sys.argv), commit=commit,
                   machine=platform.processor() or platform.machine(),
                   cpu=open("/proc/cpuinfo").read().split("model name")[1].split("\n")[0]
                   .strip(": "),
                   torch=torch.__version__, threads=args.threads, device=args.device,
                   gpu=torch.cuda.get_device_name(DEV) if DEV.type == "cuda" else None,
                   loadavg_at_end=open("/proc/loadavg").read().strip(),
                   args=vars(args), median=med, repeats=repeats,
                   note="a PyTorch implementation of the spec's computation, not the authors' code")
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(args.json) or ".")
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f, indent=2)
        os.replace(tmp, args.json)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()

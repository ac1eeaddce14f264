#!/usr/bin/env python3
"""Time the AUTHORS' OWN PyTorch MAMBPO learner per environment step (simple_tag_coop, G = 10).

What it measures
----------------
The training loop of the original code (`bin/run_experiment.py` of danielwillemsen/MAMBPO)
builds `MAMBPO(env.n_agents, env.observation_space, env.action_space, hyperpar=get_hyperpar(
"default_mambpo"))` and, on every env step, lets each agent pick an action
(`trainer.agents[j].step(obs_j, r_j, done=...)`) and then calls the trainer's per-step learning
method `trainer.step(obs_n, reward_n, action_list, done=done_n)`. This script builds the trainer
the same way, for predator-prey (3 learning predators, obs 16 each, action 2 each; SPEC §3, §11),
and times that `trainer.step` call in the steady state of training:

  * every call: one rollout of 2000*G = 20,000 start rows through the ensemble
    (`model.generate_efficient`), refilling the model buffer, then G = 10 gradient steps
    (6 critic + 3 actor + 3 alpha updates and the soft target updates each);
  * every 250th call: `model.train_models` (500 Adam steps on 512 rows). It is timed on its own
    and amortised (divided by 250), so the timed window holds no training call.

No environment is stepped (the particle env is not needed): the replay buffer B_env is filled with
synthetic random transitions (uniform obs in a plausible range), the counter is set past the
100-episode warm-up, the model is trained once, and observations/rewards fed to `trainer.step`
are random. The cost of this work does not depend on the values.

Breakdown: the harness wraps (at run time, without editing any file) the trainer's
`update_critics`, `update_actor` (actor + alpha), the module-level `update_target_networks`
that `MAMBPO.step` calls, `model.generate_efficient` (rollout) and the model buffer's
`reallocate`/`add_multiple`. What is left of `trainer.step` is reported as `other`
(input conversion, B_env insert, the 20,000-row start-row sample, the per-gradient-step batch
that the outer loop samples and the updates then ignore).

The authors' code is NOT part of this repository and must be obtained separately: a checkout of
the public repository danielwillemsen/MAMBPO (files decentralizedlearning/algs/{mambpo,models,utils}.py
and decentralizedlearning/algs/configs/config.py are all that is imported). Pass its root with
--authors-dir. If that checkout's config.py imports SACHyperPar from a sac.py that is absent
or incompatible, see the note printed on failure.

Timing caveat: ask for no more threads than there are idle cores. With --threads 2 on a 2-core
machine that is running something else, the OpenMP workers spin-wait for each other and a small
MLP update can take ~70x longer than with one thread; such numbers measure the contention, not
the code. Each run records the load average at start and end.

Usage:
  python3 experiments/pytorch-reference/authors_bench.py --authors-dir /path/to/MAMBPO \
      --threads 2 --json results/pytorch/authors_mambpo_tag_g10_t2.json
"""
import argparse
import contextlib
import json
import os
import platform
import random
import statistics
import sys
import time

import numpy as np
import torch

# SPEC values the authors' config must reproduce (SPEC §5-§7, §9, §10). Checked, not imposed.
SPEC_EXPECT = {
    "hidden_dims_actor": (128, 128),
    "hidden_dims_critic": (256, 256),
    "hidden_dims_model": (200, 200, 200, 200),
    "gamma": 0.95,
    "tau": 0.01,
    "delay": 1,
    "lr_actor": 0.003,
    "lr_critic": 0.003,
    "lr_model": 0.01,
    "l2_norm": 0.001,
    "step_random": 0,
    "update_every_n_steps": 1,
    "update_model_every_n_steps": 250,
    "n_steps": 10,
    "n_models": 10,
    "batch_size": 256,
    "weight_decay": 0.0,
    "use_model": True,
    "use_model_stochastic": True,
    "diverse": True,
    "autotune": True,
    "target_entropy": -2.0,
    "rollout_length": 1,
    "use_rollout_schedule": False,
    "real_ratio": 0.1,
    "use_common_actor": False,
    "use_common_critic": False,
    "use_centralized_critic": True,
}

N_AGENTS, ACT = 3, 2
OBS = {"tag": 16, "spread": 18}  # per agent (SPEC §11)


class _Space:
    """Stands in for a gym Box: the trainer only reads `.shape[0]`."""

    def __init__(self, n):
        self.shape = (n,)


class Clock:
    """Accumulates wall and CPU seconds per label while a wrapped callable runs."""

    def __init__(self):
        self.wall, self.cpu, self.calls = {}, {}, {}

    def wrap(self, label, fn):
        def timed(*a, **k):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*a, **k)
            finally:
                self.wall[label] = self.wall.get(label, 0.0) + time.perf_counter() - t0
                self.cpu[label] = self.cpu.get(label, 0.0) + time.process_time() - c0
                self.calls[label] = self.calls.get(label, 0) + 1
        return timed

    def reset(self):
        self.wall.clear()
        self.cpu.clear()
        self.calls.clear()


def load_authors(authors_dir):
    root = os.path.abspath(authors_dir)
    if not os.path.isfile(os.path.join(root, "decentralizedlearning", "algs", "mambpo.py")):
        sys.exit(f"{root} does not look like a MAMBPO checkout "
                 "(decentralizedlearning/algs/mambpo.py missing)")
    sys.path.insert(0, root)
    import decentralizedlearning.algs.mambpo as mambpo_mod
    try:
        from decentralizedlearning.algs.configs.config import get_hyperpar
    except ImportError as e:
        sys.exit(f"importing the authors' config failed ({e}). Their config.py imports SACHyperPar "
                 "from algs/sac.py; with a checkout where that file is missing or older than "
                 "mambpo.py, point the import at decentralizedlearning.algs.mambpo (same class, "
                 "same fields) and record the change.")
    return root, mambpo_mod, get_hyperpar


def synthetic_rows(n, d_o, d_a, rng):
    """Transitions shaped like predator-prey data: positions/relative positions within a few
    units, next obs close to obs, actions in (-1,1), rewards in {0,10,20,30} (mostly 0)."""
    o = rng.uniform(-1.5, 1.5, size=(n, d_o)).astype(np.float32)
    o2 = (o + rng.uniform(-0.1, 0.1, size=(n, d_o))).astype(np.float32)
    a = rng.uniform(-1.0, 1.0, size=(n, d_a)).astype(np.float32)
    r = (10.0 * rng.choice(4, size=n, p=[0.85, 0.1, 0.04, 0.01])).astype(np.float32)
    d = np.zeros(n, dtype=np.float32)
    return tuple(torch.from_numpy(x) for x in (o, a, r, o2, d))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--authors-dir", required=True, help="root of a danielwillemsen/MAMBPO checkout")
    p.add_argument("--config", default="default_mambpo", help="name passed to get_hyperpar")
    p.add_argument("--scenario", choices=list(OBS), default="tag",
                   help="only sets the obs dim (tag: 16, spread: 18)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--fill", type=int, default=20000, help="synthetic rows put in B_env")
    p.add_argument("--warmup", type=int, default=2, help="untimed trainer.step calls first")
    p.add_argument("--steps", type=int, default=4, help="env steps per timed repeat")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--model-train-calls", type=int, default=1,
                   help="timed train_models calls (each 500 steps); the first one is also what "
                        "puts the model in its trained state")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="also write the result document here")
    args = p.parse_args()

    loadavg_start = open("/proc/loadavg").read().strip()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)  # their buffers sample with np.random
    random.seed(args.seed)  # their rollouts pick members with random.choices
    rng = np.random.default_rng(args.seed)

    root, mambpo_mod, get_hyperpar = load_authors(args.authors_dir)
    par = get_hyperpar(args.config)
    checks = {}
    for k, v in SPEC_EXPECT.items():
        got = getattr(par, k, None)
        checks[k] = {"authors": got, "spec": v, "ok": got == v}
    mismatches = [k for k, c in checks.items() if not c["ok"]]

    obs = OBS[args.scenario]
    d_o, d_a = N_AGENTS * obs, N_AGENTS * ACT
    # The authors' code prints progress/diagnostics to stdout; keep stdout for our JSON line.
    quiet = contextlib.redirect_stdout(sys.stderr)
    with quiet:
        trainer = mambpo_mod.MAMBPO(N_AGENTS, [_Space(obs)] * N_AGENTS, [_Space(ACT)] * N_AGENTS,
                                    hyperpar=par)
    model = trainer.model
    G = trainer.par.n_steps
    M = 2000 * G  # rows per rollout, as hard-coded in MAMBPO.step

    # B_env: synthetic rows through the buffer's own bulk insert.
    trainer.real_buffer.add_multiple(synthetic_rows(args.fill, d_o, d_a, rng))

    # Put the counter past the warm-up (k > 2500) and just after a model-training call, so that
    # the timed window (< 250 calls) contains none; the agents' counters only pick the action mode.
    need = args.warmup + args.steps * args.repeats
    if need >= trainer.par.update_model_every_n_steps:
        sys.exit(f"warmup + steps*repeats = {need} must stay below "
                 f"{trainer.par.update_model_every_n_steps} (no model training in the window)")
    period = trainer.par.update_model_every_n_steps
    k0 = max(args.fill, 25 * 100 + 1) // period * period + period + 1
    trainer.step_i = k0
    for ag in trainer.agents:
        ag.step_i = k0

    # Model training: the call MAMBPO.step makes when k % 250 == 0.
    def train_model():
        with quiet:
            model.train_models(trainer.optimizer_model, trainer.real_buffer,
                               multistep_buffer=trainer.multistep_buffer)

    if args.model_train_calls < 1:
        sys.exit("--model-train-calls must be at least 1 (the model is trained once before timing)")
    train_wall, train_cpu = [], []
    for _ in range(args.model_train_calls):
        t0, c0 = time.perf_counter(), time.process_time()
        train_model()
        train_wall.append(time.perf_counter() - t0)
        train_cpu.append(time.process_time() - c0)

    # Instrument the per-step work (instance/module attributes only; no file is changed).
    clock = Clock()
    trainer.update_critics = clock.wrap("critics", trainer.update_critics)
    trainer.update_actor = clock.wrap("actor_alpha", trainer.update_actor)
    mambpo_mod.update_target_networks = clock.wrap("target_updates",
                                                   mambpo_mod.update_target_networks)
    model.generate_efficient = clock.wrap("rollout", model.generate_efficient)
    trainer.fake_buffer.reallocate = clock.wrap("model_buffer_fill", trainer.fake_buffer.reallocate)
    trainer.fake_buffer.add_multiple = clock.wrap("model_buffer_fill",
                                                  trainer.fake_buffer.add_multiple)

    def env_step():
        """One env step of run_episode's training branch, with random obs/rewards."""
        obs_n = [rng.uniform(-1.5, 1.5, size=obs).astype(np.float32) for _ in range(N_AGENTS)]
        r = float(10 * rng.integers(0, 4))
        reward_n = [r] * N_AGENTS
        done_n = [False] * N_AGENTS
        t0 = time.perf_counter()
        actions = [ag.step(obs_n[j], reward_n[j], done=done_n[0], eval=False)
                   for j, ag in enumerate(trainer.agents)]
        t1, c1 = time.perf_counter(), time.process_time()
        with quiet:
            trainer.step(obs_n, reward_n, actions, done=done_n)
        return t1 - t0, time.perf_counter() - t1, time.process_time() - c1

    for _ in range(args.warmup):
        env_step()
    if len(model.elites) != trainer.par.n_models:
        print(f"note: rollouts use {len(model.elites)} of {trainer.par.n_models} members",
              file=sys.stderr)

    parts = ["rollout", "model_buffer_fill", "critics", "actor_alpha", "target_updates"]
    repeats = []
    for rep in range(args.repeats):
        clock.reset()
        act_s, step_s, step_cpu = zip(*(env_step() for _ in range(args.steps)))
        n = args.steps
        r = {"trainer_step_ms": 1e3 * sum(step_s) / n,
             "trainer_step_cpu_ms": 1e3 * sum(step_cpu) / n,
             "action_selection_ms": 1e3 * sum(act_s) / n}
        for k in parts:
            r[k + "_ms"] = 1e3 * clock.wall.get(k, 0.0) / n
        r["gradient_steps_ms"] = r["critics_ms"] + r["actor_alpha_ms"] + r["target_updates_ms"]
        r["other_ms"] = r["trainer_step_ms"] - sum(r[k + "_ms"] for k in parts)
        repeats.append(r)
        print(f"  repeat {rep}: trainer.step {r['trainer_step_ms']:.0f} ms (rollout "
              f"{r['rollout_ms']:.0f}, model buffer {r['model_buffer_fill_ms']:.0f}, gradient "
              f"steps {r['gradient_steps_ms']:.0f}, other {r['other_ms']:.0f}); "
              f"CPU {r['trainer_step_cpu_ms']:.0f} ms", file=sys.stderr, flush=True)

    med = {k: statistics.median(r[k] for r in repeats) for k in repeats[0]}
    train_ms = 1e3 * statistics.median(train_wall)
    train_cpu_ms = 1e3 * statistics.median(train_cpu)
    amort = train_ms / period
    total = med["trainer_step_ms"] + amort
    doc = {
        "bench": "authors-mambpo-per-env-step",
        "what": "danielwillemsen/MAMBPO MAMBPO.step (+ amortised train_models), steady state",
        "authors_dir": root,
        "config": args.config,
        "scenario": args.scenario,
        "n_agents": N_AGENTS, "obs_dim": obs, "act_dim": ACT,
        "grad_steps": G, "rollout_rows": M, "ensemble": trainer.par.n_models,
        "members_used_in_rollouts": len(model.elites),
        "real_rows_per_batch": int(trainer.par.batch_size * trainer.par.real_ratio),
        "b_env_rows": trainer.real_buffer.len(),
        "ms_per_env_step": total,
        "ms_per_env_step_excl_model_training": med["trainer_step_ms"],
        "breakdown_ms": {
            "rollout": med["rollout_ms"],
            "model_buffer_fill": med["model_buffer_fill_ms"],
            "gradient_steps": med["gradient_steps_ms"],
            "critics": med["critics_ms"],
            "actor_alpha": med["actor_alpha_ms"],
            "target_updates": med["target_updates_ms"],
            "other": med["other_ms"],
            "model_training_amortised": amort,
        },
        "trainer_step_cpu_ms": med["trainer_step_cpu_ms"],
        "action_selection_ms": med["action_selection_ms"],
        "model_training_call_ms": train_ms,
        "model_training_call_cpu_ms": train_cpu_ms,
        "model_training_calls_timed": len(train_wall),
        "repeats": repeats,
        "steps_per_repeat": args.steps,
        "statistic": "median over repeats of the per-repeat mean",
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "loadavg_at_start": loadavg_start,
        "loadavg_at_end": open("/proc/loadavg").read().strip(),
        "config_mismatches_vs_spec": mismatches,
        "config_checks": checks,
        "command": " ".join([sys.executable] + sys.argv),
    }
    line = json.dumps(doc, default=str)
    print(line, flush=True)
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=2, default=str)
        os.replace(tmp, args.json)  # atomic: a reader never sees a half-written file


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Record what the AUTHORS' OWN episode loop does around the learning step.

    python3 experiments/conformance/authors_loop.py AUTHORS_DIR --scenario simple_spread \\
        --config default_masac --episodes 110 --seed 1 --out FILE.json

Runs their `bin/run_experiment.py` loop (`run_episode(env, agents, store_data=True,
trainer=trainer)` once per episode, exactly as their `train` does) and records, by wrapping
their functions at run time (no file of theirs is edited):

* per episode: the rows B_env gained, the learner calls made, the gradient steps taken
  (`update_critics` calls) and the world-model fits (`train_models` calls);
* the learner-call counter of the first gradient step and of every model fit;
* for every transition stored: whether `done` is 0, whether the action is within [-1, 1],
  whether its next observation is the observation of the next stored row of the same episode,
  and (navigation) whether the stored reward is the team reward of the *next* observation,
  recomputed from it (the alignment of reward and transition);
* summary statistics of what is stored: the mean and standard deviation of the reward and of
  every observation column, over the rows of the warm-up episodes (before any learning,
  when the behaviour is the initial actors' own).

`docs/CONFORMANCE.md` ("The loop around the step") compares these with the trainer's loop;
`host-trainer/tests/loop_conformance.rs` checks the trainer against the committed records.
"""
import argparse
import contextlib
import io
import json
import os
import random
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from authors_vectors import authors_commit, import_authors  # noqa: E402


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("authors_dir")
    p.add_argument("--scenario", required=True, choices=["simple_spread", "simple_tag_coop"])
    p.add_argument("--config", default="default_masac",
                   choices=["default_masac", "default_mambpo"])
    p.add_argument("--episodes", type=int, default=110)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", required=True)
    return p.parse_args()


def spread_reward(o_next, obs_dim):
    """The team reward of simple_spread recomputed from agent 0's part of a joint observation:
    -3 * sum over landmarks of the nearest agent's distance, -1 per colliding pair (i, j) for
    every ordered pair including i = j (radius 0.15 each)."""
    o0 = o_next[:obs_dim]
    landmarks = [o0[4 + 2 * l: 6 + 2 * l] for l in range(3)]          # L_l - p_0
    others = [np.zeros(2)] + [o0[10 + 2 * j: 12 + 2 * j] for j in range(2)]  # p_j - p_0
    dmin = sum(min(np.linalg.norm(l - p) for p in others) for l in landmarks)
    collisions = sum(1 for a in others for b in others if np.linalg.norm(a - b) < 0.3)
    return -3.0 * dmin - collisions


def main():
    args = parse_args()
    torch.set_num_threads(1)
    EnvWrapper, get_hyperpar, MAMBPO, models, run_episode = import_authors(args.authors_dir)
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    with contextlib.redirect_stdout(io.StringIO()):
        env = EnvWrapper("particle", args.scenario, n_agents=3, randomized=False)
        env.reset()
        trainer = MAMBPO(env.n_agents, env.observation_space, env.action_space,
                         hyperpar=get_hyperpar(args.config))
    obs_dim = trainer.obs_dims[0]

    counts = {"calls": 0, "grad_steps": 0, "fits": 0}
    first = {"grad_step_k": None, "fit_ks": []}
    orig_update_critics = trainer.update_critics

    def update_critics(b):
        if first["grad_step_k"] is None:
            first["grad_step_k"] = trainer.step_i
        counts["grad_steps"] += 1
        return orig_update_critics(b)

    trainer.update_critics = update_critics
    if trainer.model is not None:
        orig_train = trainer.model.train_models

        def train_models(*a, **kw):
            first["fit_ks"].append(trainer.step_i)
            counts["fits"] += 1
            with contextlib.redirect_stdout(io.StringIO()):
                return orig_train(*a, **kw)

        trainer.model.train_models = train_models
    orig_step = trainer.step

    def step(*a, **kw):
        counts["calls"] += 1
        return orig_step(*a, **kw)

    trainer.step = step

    per_episode = []
    checks = {"rows": 0, "done_nonzero": 0, "action_outside": 0, "chain_breaks": 0,
              "reward_mismatch": 0, "reward_max_abs_err": 0.0}
    warm_rows = []
    for e in range(args.episodes):
        before = dict(counts)
        rows_before = trainer.real_buffer.current_size
        with contextlib.redirect_stdout(io.StringIO()):
            run_episode(env, trainer.agents, store_data=True, trainer=trainer)
        rows_after = trainer.real_buffer.current_size
        per_episode.append({"rows": rows_after - rows_before,
                            **{k: counts[k] - before[k] for k in counts}})
        buf = trainer.real_buffer
        o = buf.o[rows_before:rows_after].numpy().astype(np.float64)
        a = buf.a[rows_before:rows_after].numpy()
        r = buf.r[rows_before:rows_after].numpy().astype(np.float64)
        o2 = buf.o_next[rows_before:rows_after].numpy().astype(np.float64)
        d = buf.done[rows_before:rows_after].numpy()
        checks["rows"] += len(r)
        checks["done_nonzero"] += int((d != 0).sum())
        checks["action_outside"] += int((np.abs(a) > 1).sum())
        checks["chain_breaks"] += int((np.abs(o2[:-1] - o[1:]) > 0).any(axis=1).sum())
        if args.scenario == "simple_spread":
            for t in range(len(r)):
                err = abs(spread_reward(o2[t], obs_dim) - r[t])
                checks["reward_max_abs_err"] = max(checks["reward_max_abs_err"], err)
                checks["reward_mismatch"] += int(err > 1e-4)
        if trainer.step_i <= 2500:
            warm_rows.append(np.concatenate([r[:, None], o], axis=1))
    warm = np.concatenate(warm_rows)
    doc = {
        "format": "mambpo-loop/1",
        "source": {"authors_commit": authors_commit(args.authors_dir), "torch": torch.__version__,
                   "command": " ".join(["authors_loop.py", "AUTHORS_DIR"] + sys.argv[2:])},
        "scenario": args.scenario, "config": args.config, "seed": args.seed,
        "episodes": args.episodes, "grad_steps_per_call": trainer.par.n_steps,
        "per_episode": per_episode,
        "first_grad_step_k": first["grad_step_k"], "fit_ks": first["fit_ks"],
        "checks": checks,
        "warmup_rows": int(warm.shape[0]),
        "warmup_mean": [float(x) for x in warm.mean(axis=0)],
        "warmup_std": [float(x) for x in warm.std(axis=0)],
    }
    tmp = args.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f, indent=1)
    os.replace(tmp, args.out)
    print("wrote %s: %d episodes, first gradient step at k=%s, fits at %s, checks %s" % (
        args.out, args.episodes, first["grad_step_k"], first["fit_ks"][:4], checks))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Train the AUTHORS' OWN MASAC/MAMBPO code on this machine: the reference learning curve.

This drives a checkout of the public repository danielwillemsen/MAMBPO (not part of this
project; obtain it separately, with its particle-world submodule
danielwillemsen/multiagent-particle-envs at the commit its submodule pins) exactly as its
`bin/run_experiment.py` does: `EnvWrapper("particle", SCENARIO)`, `MAMBPO(..., hyperpar=
get_hyperpar(CONFIG))`, then the authors' own `run_episode(env, agents, store_data=True,
trainer=trainer)` once per training episode. Nothing of theirs is edited or re-implemented;
this script only adds what a long job needs around their loop:

* seeds: `random`, `numpy` and `torch` are seeded from `--seed` (the authors set none);
* checkpoints: at the start of every episode whose index is divisible by 250 (as their
  `store_networks` does) and after the last episode, each agent's actor weights and log alpha
  are written to `OUT/actors/ep_NNNNNN.json` (PyTorch layout, float32 values), which
  `host-trainer import-actors` turns into policy blobs for `firmware-sim run` / `host-trainer
  eval` (docs/EVIDENCE.md);
* metrics: `OUT/metrics.jsonl`, one line per episode: the return of agent 0 (all agents get the
  same team reward), the number of env steps so far, and every agent's alpha;
* resume: every `--resume-every-s` seconds (at an episode boundary) the whole trainer, the
  environment and the three random generators' states are pickled atomically to
  `OUT/resume.pt` (the world is rebuilt on resume: each episode starts with a full
  reset); a killed run started again with the same arguments continues from there
  (metrics lines written after that point are dropped and written again).

Usage:
  OMP_NUM_THREADS=1 python3 experiments/authors-reference/authors_train.py AUTHORS_DIR \\
      --scenario simple_spread --config default_masac --seed 1 --episodes 5000 \\
      --out runs/authors/nav_masac_seed1

Needs: torch, numpy, gym==0.17.2 (the version the authors pinned; their particle world imports
gym's spaces). Threads: one by default (`--threads`).
"""
import argparse
import json
import os
import random
import sys
import time


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("authors_dir", help="checkout of danielwillemsen/MAMBPO (with its submodule)")
    p.add_argument("--scenario", required=True, choices=["simple_spread", "simple_tag_coop"])
    p.add_argument("--config", default="default_masac",
                   choices=["default_masac", "default_mambpo"])
    p.add_argument("--grad-steps", type=int, default=None,
                   help="override n_steps (G) of the config, e.g. 10 for MASAC (10 steps)")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--episodes", type=int, default=5000)
    p.add_argument("--checkpoint-every", type=int, default=250)
    p.add_argument("--resume-every-s", type=float, default=600.0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", required=True)
    return p.parse_args()


def import_authors(root):
    """Puts the authors' code on the path the way their bin/run_experiment.py does."""
    root = os.path.abspath(root)
    for sub in ["decentralizedlearning/submodules/multiagent_particle_envs",
                "decentralizedlearning", ""]:
        sys.path.insert(1, os.path.join(root, sub))
    # Their particle world prints a greeting on every make_env; keep our stdout readable.
    import contextlib
    import io
    with contextlib.redirect_stdout(io.StringIO()):
        from envwrapper import EnvWrapper  # noqa: F401
        from decentralizedlearning.algs.configs.config import get_hyperpar  # noqa: F401
        from decentralizedlearning.algs.mambpo import MAMBPO  # noqa: F401
        import bin.run_experiment as run_experiment  # noqa: F401
    return EnvWrapper, get_hyperpar, MAMBPO, run_experiment.run_episode


def make_env(EnvWrapper, scenario):
    """The training world as their run_experiment.py builds it."""
    import contextlib
    import io
    with contextlib.redirect_stdout(io.StringIO()):
        return EnvWrapper("particle", scenario, n_agents=3, randomized=False)


def f32_list(t):
    import numpy as np
    a = t.detach().cpu().numpy().astype(np.float32)
    return [float(x) for x in a.reshape(-1)], list(a.shape)


def write_atomic(path, text_or_bytes, binary=False):
    tmp = path + ".tmp"
    with open(tmp, "wb" if binary else "w") as f:
        f.write(text_or_bytes)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def dump_actors(trainer, episode, out, meta):
    """Each agent's actor (PyTorch names and shapes) and log alpha after `episode` episodes."""
    agents = []
    for agent in trainer.agents:
        tensors = {}
        for name, t in agent.actor.state_dict().items():
            values, shape = f32_list(t)
            tensors[name] = {"shape": shape, "values": values}
        log_alpha = float(agent.log_alpha.detach().item()) if hasattr(agent, "log_alpha") else None
        agents.append({"tensors": tensors, "log_alpha": log_alpha, "alpha": float(agent.alpha)})
    doc = dict(meta, episode=episode, format="authors-actors/1", agents=agents)
    os.makedirs(os.path.join(out, "actors"), exist_ok=True)
    write_atomic(os.path.join(out, "actors", "ep_%06d.json" % episode), json.dumps(doc))


def main():
    args = parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    import numpy as np
    import torch
    torch.set_num_threads(args.threads)
    EnvWrapper, get_hyperpar, MAMBPO, run_episode = import_authors(args.authors_dir)
    os.makedirs(args.out, exist_ok=True)
    resume_path = os.path.join(args.out, "resume.pt")
    metrics_path = os.path.join(args.out, "metrics.jsonl")
    meta = {"scenario": args.scenario, "config": args.config, "seed": args.seed,
            "grad_steps": args.grad_steps}

    if os.path.exists(resume_path):
        state = torch.load(resume_path, weights_only=False)
        if state["meta"] != meta:
            sys.exit("error: %s was written by another run (%s), not %s"
                     % (resume_path, state["meta"], meta))
        trainer, episode, step_tot = state["trainer"], state["episode"], state["step_tot"]
        # The world is rebuilt, not unpickled (its scenario module is loaded by file path):
        # every episode starts with a full reset, so nothing of it carries over between
        # episodes. Building it draws from numpy's generator, so that is restored afterwards.
        env = make_env(EnvWrapper, args.scenario)
        random.setstate(state["random"])
        np.random.set_state(state["numpy"])
        torch.set_rng_state(state["torch"])
        with open(metrics_path) as f:
            lines = f.readlines()[: state["metrics_lines"]]
        write_atomic(metrics_path, "".join(lines))
        print("resumed at episode %d" % episode, flush=True)
    else:
        random.seed(args.seed)
        np.random.seed(args.seed)
        torch.manual_seed(args.seed)
        import contextlib
        import io
        with contextlib.redirect_stdout(io.StringIO()):
            env = make_env(EnvWrapper, args.scenario)
            par = get_hyperpar(args.config)
            if args.grad_steps is not None:
                par.n_steps = args.grad_steps
            env.reset()
            trainer = MAMBPO(env.n_agents, env.observation_space, env.action_space,
                             hyperpar=par)
        episode, step_tot = 0, 0
        write_atomic(metrics_path, "")
        with open(os.path.join(args.out, "hyperpar.json"), "w") as f:
            json.dump({k: v for k, v in trainer.par.__dict__.items()}, f, indent=1,
                      default=str)

    last_save = time.time()
    t0 = time.time()
    with open(metrics_path, "a") as metrics:
        while episode < args.episodes:
            if episode % args.checkpoint_every == 0:
                dump_actors(trainer, episode, args.out, meta)
            score, steps, _ = run_episode(env, trainer.agents, render=False, store_data=True,
                                          trainer=trainer)
            step_tot += steps
            episode += 1
            line = {"episode": episode - 1, "env_steps": step_tot, "return": float(score[0]),
                    "alpha": [float(a.alpha) for a in trainer.agents],
                    "wall_s": round(time.time() - t0, 3)}
            metrics.write(json.dumps(line) + "\n")
            metrics.flush()
            if episode % 50 == 0:
                print("episode %d return %.2f alpha %s (%.1f s)" % (
                    episode, score[0], ["%.3f" % a.alpha for a in trainer.agents],
                    time.time() - t0), flush=True)
            if time.time() - last_save >= args.resume_every_s or episode == args.episodes:
                os.fsync(metrics.fileno())
                with open(metrics_path) as f:
                    n_lines = sum(1 for _ in f)
                state = {"meta": meta, "trainer": trainer, "episode": episode,
                         "step_tot": step_tot, "random": random.getstate(),
                         "numpy": np.random.get_state(), "torch": torch.get_rng_state(),
                         "metrics_lines": n_lines}
                tmp = resume_path + ".tmp"
                torch.save(state, tmp)
                os.replace(tmp, resume_path)
                last_save = time.time()
    dump_actors(trainer, episode, args.out, meta)
    print("done: %d episodes" % episode, flush=True)


if __name__ == "__main__":
    main()

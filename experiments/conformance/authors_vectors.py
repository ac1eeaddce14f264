#!/usr/bin/env python3
"""Record conformance vectors from the AUTHORS' OWN MASAC/MAMBPO code.

    python3 experiments/conformance/authors_vectors.py AUTHORS_DIR --scenario simple_spread \\
        --seed 1 --out FILE.json [--config default_masac|default_mambpo] [--calls 3] \\
        [--hidden-actor 128 --hidden-critic 256 --hidden-model 200]

AUTHORS_DIR is a checkout of the public repository danielwillemsen/MAMBPO with its particle-world
submodule (danielwillemsen/multiagent-particle-envs at the commit the submodule pins). It is not
part of this project. Nothing in it is edited: the script builds the authors' objects exactly as
their `bin/run_experiment.py` does (`EnvWrapper("particle", S)`, `MAMBPO(...,
hyperpar=get_hyperpar(CONFIG))`), lets their own `run_episode` loop fill the real buffer, and
records what their code does by wrapping functions at run time:

* `numpy.random.randint` (the replay buffer's row draws) inside `MAMBPO.sample_batch`, so every
  batch an update draws is recorded by role (the batch the outer loop of `MAMBPO.step` draws
  and then discards is not one of them);
* `torch.distributions.normal._standard_normal` (every reparameterisation noise: the target
  actors in the critic update, the actor update, the alpha update, the rollouts' actions);
* `torch.normal` and `random.choices` inside `EnsembleModel.generate_efficient` (the rollout's
  Gaussian noise and its member choice);
* `torch.Tensor.backward` (every loss, in the order the updates run).

What is recorded (docs/CONFORMANCE.md gives the file format, field by field):

1. the state before the first recorded call: every network of every agent (actor, twin critics,
   their targets) in PyTorch layout, log alpha, the Adam states, the real buffer B_env, the
   learner-call counter k and the previous call's observation and action;
2. `--calls` consecutive learner calls `trainer.step(o, r, a, done)` made by their own
   `run_episode` from the first step of an episode: the call's inputs, every draw of every
   gradient step by role, every loss, and after the call every parameter, Adam moment and
   log alpha. After the warm-up episodes the counter is set past the 100-episode warm-up (to
   the start of episode 101), so every call trains (that is the only state the script sets),
   and their loop learns for `--learn-episodes` episodes before the recording starts, so that
   the target networks, the Adam moments and alpha have moved away from their initial values;
3. with `--config default_mambpo`, instead of the calls (whose gradient steps are MASAC's, on
   rows of the 20,000-row model buffer): the ensemble's initial parameters, one fit of
   `--model-steps` AMSGrad steps (their `EnsembleModel.update_step`, the body of their
   `train_models` loop) on recorded batches of 512 rows of B_env, with each step's loss and the
   parameters and AMSGrad moments after the fit; and one rollout batch of `--rollout-rows`
   rows from their `generate_efficient` with the current actors: start rows, action noise,
   member per row, that member's Gaussian noise, and the rows produced.

The network widths default to the authors' (`default_masac` / `default_mambpo`: actor 128,
critic 256, model 4 x 200); smaller `--hidden-*` values make small files (the vectors committed
to this repository use them) and change nothing else.

Needs torch, numpy and gym==0.17.2 (the authors' pin; their particle world imports gym's spaces).
"""
import argparse
import base64
import contextlib
import io
import json
import os
import random
import subprocess
import sys

import numpy as np
import torch

FORMAT = "mambpo-conformance/1"


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("authors_dir")
    p.add_argument("--scenario", required=True, choices=["simple_spread", "simple_tag_coop"])
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--config", default="default_masac",
                   choices=["default_masac", "default_mambpo"])
    p.add_argument("--calls", type=int, default=3, help="learner calls to record (>= 3)")
    p.add_argument("--grad-steps", type=int, default=None, help="override n_steps (G)")
    p.add_argument("--warm-episodes", type=int, default=11,
                   help="episodes of their loop that fill B_env before the recorded calls "
                        "(11 give 264 rows, more than one 256-row batch)")
    p.add_argument("--learn-episodes", type=int, default=2,
                   help="episodes of their loop that learn (past the warm-up) before the recorded "
                        "calls, so that target networks, Adam moments and alpha have moved away "
                        "from their initial values")
    p.add_argument("--hidden-actor", type=int, default=None)
    p.add_argument("--hidden-critic", type=int, default=None)
    p.add_argument("--hidden-model", type=int, default=None)
    p.add_argument("--model-steps", type=int, default=3)
    p.add_argument("--rollout-rows", type=int, default=64)
    return p.parse_args()


def import_authors(root):
    root = os.path.abspath(root)
    for sub in ["decentralizedlearning/submodules/multiagent_particle_envs",
                "decentralizedlearning", ""]:
        sys.path.insert(1, os.path.join(root, sub))
    with contextlib.redirect_stdout(io.StringIO()):
        from envwrapper import EnvWrapper
        from decentralizedlearning.algs.configs.config import get_hyperpar
        from decentralizedlearning.algs.mambpo import MAMBPO
        import decentralizedlearning.algs.models as models
        import bin.run_experiment as run_experiment
    return EnvWrapper, get_hyperpar, MAMBPO, models, run_experiment.run_episode


def authors_commit(root):
    try:
        return subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except Exception:
        return None


# ---------------------------------------------------------------------------------------------
# Encoding: every tensor is {"shape": [...], "f32le": base64 of its float32 values, row-major}.

def enc(t):
    a = np.ascontiguousarray(torch.as_tensor(t).detach().cpu().numpy().astype("<f4"))
    return {"shape": list(a.shape), "f32le": base64.b64encode(a.tobytes()).decode("ascii")}


def enc_idx(a):
    return [int(x) for x in np.asarray(a).reshape(-1)]


def net_params(net):
    return {name: enc(t) for name, t in net.state_dict().items()}


def adam_state(opt, params, amsgrad=False):
    """Per parameter (in `params` order): step, exp_avg, exp_avg_sq (and max_exp_avg_sq)."""
    out = []
    for p in params:
        st = opt.state.get(p, {})
        if not st:
            z = torch.zeros_like(p)
            entry = {"step": 0, "exp_avg": enc(z), "exp_avg_sq": enc(z)}
            if amsgrad:
                entry["max_exp_avg_sq"] = enc(z)
        else:
            entry = {"step": int(torch.as_tensor(st["step"]).item()),
                     "exp_avg": enc(st["exp_avg"]), "exp_avg_sq": enc(st["exp_avg_sq"])}
            if amsgrad:
                entry["max_exp_avg_sq"] = enc(st["max_exp_avg_sq"])
        out.append(entry)
    return out


def agent_state(agent):
    return {
        "actor": net_params(agent.actor),
        "actor_target": net_params(agent.actor_target),
        "critics": [net_params(c) for c in agent.critics],
        "critic_targets": [net_params(c) for c in agent.critics_target],
        "log_alpha": float(agent.log_alpha.detach().item()),
        "actor_adam": adam_state(agent.actor_optimizer, list(agent.actor.parameters())),
        "critic_adam": [adam_state(o, list(c.parameters()))
                        for o, c in zip(agent.critics_optimizer, agent.critics)],
        "alpha_adam": adam_state(agent.optimizer_alpha, [agent.log_alpha])[0],
    }


def buffer_state(buf):
    n = buf.current_size
    return {"rows": int(n), "next_idx": int(buf.next_idx), "capacity": int(buf.max_size),
            "obs": enc(buf.o[:n]), "act": enc(buf.a[:n]), "rew": enc(buf.r[:n]),
            "next_obs": enc(buf.o_next[:n]), "done": enc(buf.done[:n])}


# ---------------------------------------------------------------------------------------------
# Run-time recorders.

class Recorder:
    """Collects the draws and losses of whatever runs while it is active."""

    def __init__(self):
        self.active = False
        self.batches = []      # one list of index arrays per sample_batch call
        self.in_batch = None
        self.noise = []        # every _standard_normal output
        self.losses = []       # every backward() loss value
        self.gauss = []        # torch.normal noise (rollouts)
        self.norms = []        # clip_grad_norm_ results: the actors' gradient norms
        self.choices = []      # random.choices results (rollouts)

    def reset(self):
        self.__init__()
        self.active = True


def install(rec, trainer, models):
    orig_randint = np.random.randint

    def randint(*a, **kw):
        out = orig_randint(*a, **kw)
        if rec.active and rec.in_batch is not None:
            rec.in_batch.append(np.array(out))
        return out

    np.random.randint = randint

    orig_sample_batch = type(trainer).sample_batch

    def sample_batch():
        rec.in_batch = []
        try:
            return orig_sample_batch(trainer)
        finally:
            if rec.active:
                rec.batches.append(rec.in_batch)
            rec.in_batch = None

    trainer.sample_batch = sample_batch

    import torch.distributions.normal as normal_mod
    orig_std_normal = normal_mod._standard_normal

    def std_normal(*a, **kw):
        out = orig_std_normal(*a, **kw)
        if rec.active:
            rec.noise.append(out.detach().clone())
        return out

    normal_mod._standard_normal = std_normal

    orig_backward = torch.Tensor.backward

    def backward(self, *a, **kw):
        if rec.active:
            rec.losses.append(float(self.detach().item()))
        return orig_backward(self, *a, **kw)

    torch.Tensor.backward = backward

    orig_clip = torch.nn.utils.clip_grad_norm_

    def clip(*a, **kw):
        norm = orig_clip(*a, **kw)
        if rec.active:
            rec.norms.append(float(norm))
        return norm

    torch.nn.utils.clip_grad_norm_ = clip

    # The rollout's Gaussian sample, torch.normal(mean, std): drawn here as mean + std·z with
    # z ~ N(0, 1) (how torch computes it), so that z itself can be recorded.
    orig_normal = torch.normal

    def normal(mean, std, *a, **kw):
        if rec.active and torch.is_tensor(mean) and torch.is_tensor(std) and not a and not kw:
            z = torch.randn_like(mean)
            rec.gauss.append(z.clone())
            return mean + std * z
        return orig_normal(mean, std, *a, **kw)

    models.torch.normal = normal

    orig_choices = random.choices

    def choices(*a, **kw):
        out = orig_choices(*a, **kw)
        if rec.active:
            rec.choices.append(list(out))
        return out

    models.random.choices = choices


# ---------------------------------------------------------------------------------------------

def main():
    args = parse_args()
    if args.calls < 3:
        sys.exit("error: --calls must be at least 3")
    torch.set_num_threads(1)
    EnvWrapper, get_hyperpar, MAMBPO, models, run_episode = import_authors(args.authors_dir)
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)

    par = get_hyperpar(args.config)
    if args.hidden_actor:
        par.hidden_dims_actor = (args.hidden_actor,) * len(par.hidden_dims_actor)
    if args.hidden_critic:
        par.hidden_dims_critic = (args.hidden_critic,) * len(par.hidden_dims_critic)
    if args.hidden_model:
        par.hidden_dims_model = (args.hidden_model,) * len(par.hidden_dims_model)
    if args.grad_steps is not None:
        par.n_steps = args.grad_steps
    with contextlib.redirect_stdout(io.StringIO()):
        env = EnvWrapper("particle", args.scenario, n_agents=3, randomized=False)
        env.reset()
        trainer = MAMBPO(env.n_agents, env.observation_space, env.action_space, hyperpar=par)
    agents = trainer.agents
    rec = Recorder()
    install(rec, trainer, models)

    doc = {
        "format": FORMAT,
        "source": {"authors_commit": authors_commit(args.authors_dir),
                   "torch": torch.__version__, "numpy": np.__version__,
                   "command": " ".join(["authors_vectors.py", "AUTHORS_DIR"] + sys.argv[2:])},
        "scenario": args.scenario, "seed": args.seed, "config": args.config,
        "hyper": {
            "gamma": par.gamma, "tau": par.tau, "lr_actor": par.lr_actor,
            "lr_critic": par.lr_critic, "lr_model": par.lr_model, "l2_model": par.l2_norm,
            "batch_size": par.batch_size,
            "real_rows": int(par.batch_size * par.real_ratio),
            "grad_steps": par.n_steps, "target_entropy": par.target_entropy,
            "actor_hidden": list(par.hidden_dims_actor),
            "critic_hidden": list(par.hidden_dims_critic),
            "model_hidden": list(par.hidden_dims_model), "members": par.n_models,
            "use_model": par.use_model,
        },
        "dims": {"agents": env.n_agents, "obs": trainer.obs_dims[0], "act": trainer.action_dims[0]},
    }

    # Their own loop fills B_env (no update runs: the counter is below the warm-up).
    for _ in range(args.warm_episodes):
        with contextlib.redirect_stdout(io.StringIO()):
            run_episode(env, agents, store_data=True, trainer=trainer)
    # The next call is the first of episode 101: past the 100-episode warm-up of MAMBPO.step.
    # Their loop then learns for --learn-episodes episodes before the recording starts.
    k0 = 25 * 101
    trainer.step_i = k0
    for a in agents:
        a.step_i = k0
    if not par.use_model:
        for _ in range(args.learn_episodes):
            with contextlib.redirect_stdout(io.StringIO()):
                run_episode(env, agents, store_data=True, trainer=trainer)

    doc["initial"] = {"k": trainer.step_i, "buffer": buffer_state(trainer.real_buffer),
                      "agents": [agent_state(a) for a in agents]}
    if par.use_model:
        # MAMBPO's files hold the world model's part: its gradient steps are MASAC's, on
        # rows of the 20,000-row model buffer, which the MASAC files already cover.
        doc["model"] = record_model(trainer, rec, args)
        doc["calls"] = []
        write(doc, args.out)
        print("wrote %s: model fit of %d steps, rollout of %d rows" % (
            args.out, args.model_steps, args.rollout_rows))
        return

    # K learner calls, made by their run_episode from the first step of an episode.
    calls = []
    orig_step = trainer.step

    class Enough(Exception):
        pass

    def step(o, r, a, done=False, **kw):
        if len(calls) == args.calls:
            raise Enough
        had_old = trainer.o_old is not None
        k = trainer.step_i
        rec.reset()
        orig_update_critics = trainer.update_critics
        orig_update_actor = trainer.update_actor
        marks = []

        def update_critics(b):
            marks.append(("critic", len(rec.batches), len(rec.noise), len(rec.losses)))
            return orig_update_critics(b)

        def update_actor(b):
            marks.append(("actor", len(rec.batches), len(rec.noise), len(rec.losses)))
            return orig_update_actor(b)

        trainer.update_critics, trainer.update_actor = update_critics, update_actor
        try:
            orig_step(o, r, a, done=done, **kw)
        finally:
            trainer.update_critics, trainer.update_actor = orig_update_critics, orig_update_actor
            rec.active = False
        n = env.n_agents
        steps = []
        # Per gradient step: update_critics (n batches, n·n noises, 2n losses), then
        # update_actor (n batches, 2n noises, 2n losses: n actor then n alpha).
        for g in range(0, len(marks), 2):
            (_, b0, z0, l0), (_, b1, z1, l1) = marks[g], marks[g + 1]
            cb = rec.batches[b0:b0 + n]
            ab = rec.batches[b1:b1 + n]
            tz = rec.noise[z0:z0 + n * n]
            az = rec.noise[z1:z1 + 2 * n]
            losses = rec.losses[l0:l0 + 2 * n] + rec.losses[l1:l1 + 2 * n]
            norms = rec.norms[(g // 2) * n:(g // 2 + 1) * n]
            steps.append({
                "critic_rows": [enc_idx(np.concatenate(b)) for b in cb],
                "target_noise": [enc(torch.cat(tz[i * n:(i + 1) * n], dim=0)) for i in range(n)],
                "actor_rows": [enc_idx(np.concatenate(b)) for b in ab],
                "actor_noise": [enc(az[i]) for i in range(n)],
                "alpha_noise": [enc(az[n + i]) for i in range(n)],
                "losses": {"critic": [losses[2 * i:2 * i + 2] for i in range(n)],
                           "actor": losses[2 * n:3 * n], "alpha": losses[3 * n:4 * n]},
                # Informational: each actor's gradient norm before clipping at 0.5.
                "actor_grad_norm": norms,
            })
        calls.append({
            "k": k, "stored_transition": had_old,
            "input": {"obs": enc(torch.cat([torch.tensor(x, dtype=torch.float) for x in o])),
                      "reward": float(np.float32(np.mean(r))),
                      "act": enc(torch.cat([torch.tensor(x, dtype=torch.float) for x in a]))},
            "steps": steps,
            "after": {"agents": [agent_state(ag) for ag in agents],
                      "buffer_rows": int(trainer.real_buffer.current_size)},
        })

    trainer.step = step
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            run_episode(env, agents, store_data=True, trainer=trainer)
    except Enough:
        pass
    if len(calls) < args.calls:
        sys.exit("error: only %d learner calls were recorded" % len(calls))
    doc["calls"] = calls
    write(doc, args.out)
    print("wrote %s: %d calls, %d gradient steps each" % (args.out, len(calls),
                                                       len(calls[0]["steps"])))


def write(doc, path):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f)
    os.replace(tmp, path)


def record_model(trainer, rec, args):
    """One fit of the ensemble and one rollout batch, on the current B_env and actors."""
    model, optim = trainer.model, trainer.optimizer_model
    params = list(model.parameters())
    out = {"initial": [{name: enc(t) for name, t in m.state_dict().items()}
                       for m in model.models]}
    # The fit: the body of their train_models loop, --model-steps times.
    fit = []
    for _ in range(args.model_steps):
        rec.reset()
        rec.in_batch = []
        batch = trainer.real_buffer.sample_tensors(n=512)
        rows = enc_idx(np.concatenate(rec.in_batch))
        rec.in_batch = None
        with contextlib.redirect_stdout(io.StringIO()):
            model.update_step(optim, batch)
        rec.active = False
        fit.append({"rows": rows, "loss": rec.losses[0]})
    out["fit"] = {"steps": fit,
                  "after": [{name: enc(t) for name, t in m.state_dict().items()}
                            for m in model.models],
                  "adam": adam_state(optim, params, amsgrad=True),
                  "param_names": ["models.%d.%s" % (i, name) for i, m in enumerate(model.models)
                                  for name, _ in m.named_parameters()]}
    # One rollout batch, as MAMBPO.step generates it (with --rollout-rows start rows).
    n_rows = args.rollout_rows
    rec.reset()
    rec.in_batch = []
    samples = trainer.real_buffer.sample_tensors(n=n_rows)
    start = enc_idx(np.concatenate(rec.in_batch))
    rec.in_batch = None
    produced = model.generate_efficient(samples, [a.actor for a in trainer.agents],
                                        diverse=True, batch_size=n_rows,
                                        obs_i_per_agent=trainer.obs_i_per_agent,
                                        act_i_per_agent=trainer.act_i_per_agent)
    rec.active = False
    o, a, r, o_next, done = produced[0]
    member = rec.choices[0]
    z_obs, z_rew = rec.gauss[0], rec.gauss[1]   # [E, rows, D_o], [E, rows, 1]
    idx = torch.arange(n_rows)
    out["rollout"] = {
        "start_rows": start,
        "action_noise": [enc(z) for z in rec.noise],          # one [rows, 2] per agent
        "member": [int(m) for m in member],
        "obs_noise": enc(z_obs[member, idx, :]),
        "reward_noise": enc(z_rew[member, idx, :].squeeze(-1)),
        "rows": {"obs": enc(o), "act": enc(a), "rew": enc(r), "next_obs": enc(o_next),
                 "done": enc(done)},
    }
    return out


if __name__ == "__main__":
    main()

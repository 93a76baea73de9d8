#!/usr/bin/env python3
"""Records one PPO and one A2C update of Stable-Baselines3 itself, for rlforge's loss tests.

Writes crates/rlforge-agents/tests/data/sb3_updates.json. For each case, SB3's own
``PPO.train()`` / ``A2C.train()`` runs once on a rollout buffer filled by hand (random
observations, actions, advantages and returns from a fixed numpy seed; old log-probs and
values near the current policy's, so that PPO's ratio clip is active on some rows), with
``n_epochs=1`` and one minibatch of the whole buffer: one gradient step. Recorded, with the
parameters named as rlforge names them (``actor.layers.0.weight``, ..., ``log_std``; torch's
``[out, in]`` layout, which is rlforge's):

* the parameters before the step, and the rollout (so rlforge starts from the same state);
* the gradient after ``clip_grad_norm_`` (captured just before ``optimizer.step()``), the
  gradient norm before clipping, and the parameters after the step;
* the losses SB3 logs (``train/policy_gradient_loss``, ``train/value_loss``, ...).

Cases: PPO on CartPole-v1 (discrete, advantage normalisation on) and Pendulum-v1 (Gaussian,
state-independent log-std), A2C on CartPole-v1 (torch RMSprop) and Pendulum-v1.

Usage (the test venv has SB3 and torch): ``.venv/bin/python scripts/record_sb3_updates.py``
"""

from __future__ import annotations

import json
import pathlib
from typing import Any, Dict, List

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch as th
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.logger import configure

OUT = (pathlib.Path(__file__).resolve().parents[1] / "crates" / "rlforge-agents" / "tests"
       / "data" / "sb3_updates.json")
ROWS = 48

# SB3's parameter names -> rlforge's (separate actor and critic MLPs of 16, 16, tanh).
NAMES = {
    "mlp_extractor.policy_net.0": "actor.layers.0",
    "mlp_extractor.policy_net.2": "actor.layers.1",
    "action_net": "actor.layers.2",
    "mlp_extractor.value_net.0": "critic.layers.0",
    "mlp_extractor.value_net.2": "critic.layers.1",
    "value_net": "critic.layers.2",
}


def rl_name(sb3: str) -> str:
    if sb3 == "log_std":
        return "log_std"
    layer, kind = sb3.rsplit(".", 1)
    return f"{NAMES[layer]}.{kind}"


def named(model: Any, what: str) -> Dict[str, List[float]]:
    out = {}
    for name, p in model.policy.named_parameters():
        t = p.detach() if what == "data" else p.grad
        out[rl_name(name)] = [float(x) for x in t.reshape(-1).tolist()]
    return out


def record(algo: str, env_id: str, seed: int) -> Dict[str, Any]:
    th.manual_seed(seed)
    env = gym.make(env_id)
    common = dict(n_steps=ROWS, seed=seed, device="cpu", policy_kwargs=dict(net_arch=[16, 16]))
    if algo == "ppo":
        hyper = dict(learning_rate=3e-3, ent_coef=0.01, vf_coef=0.5, max_grad_norm=0.5,
                     clip_range=0.2, normalize_advantage=True)
        model = PPO("MlpPolicy", env, batch_size=ROWS, n_epochs=1, **common, **hyper)
    else:
        hyper = dict(learning_rate=7e-4, ent_coef=0.01, vf_coef=0.5, max_grad_norm=0.25,
                     rms_prop_eps=1e-5, normalize_advantage=False)
        model = A2C("MlpPolicy", env, **common, **hyper)
    model.set_logger(configure(folder=None, format_strings=[]))
    policy = model.policy
    rng = np.random.default_rng(seed)
    obs_dim = env.observation_space.shape[0]
    obs = rng.uniform(-1.0, 1.0, size=(ROWS, obs_dim)).astype(np.float32)
    if isinstance(env.action_space, gym.spaces.Discrete):
        actions = rng.integers(0, env.action_space.n, size=(ROWS, 1)).astype(np.float32)
    else:
        actions = rng.normal(0.0, 1.0, size=(ROWS, env.action_space.shape[0])).astype(np.float32)
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    act_t = th.as_tensor(actions[:, 0]).long() if discrete else th.as_tensor(actions)
    with th.no_grad():
        values, logp, _ = policy.evaluate_actions(th.as_tensor(obs), act_t)
    old_logp = logp.numpy() + rng.uniform(-0.4, 0.4, size=ROWS).astype(np.float32)
    old_values = values.numpy().reshape(-1) + rng.uniform(-0.3, 0.3, size=ROWS).astype(np.float32)
    advantages = rng.normal(0.0, 1.0, size=ROWS).astype(np.float32)
    returns = rng.normal(0.0, 1.0, size=ROWS).astype(np.float32)
    rb = model.rollout_buffer
    rb.observations[:] = obs.reshape(ROWS, 1, obs_dim)
    rb.actions[:] = actions.reshape(ROWS, 1, -1)
    rb.log_probs[:] = old_logp.reshape(ROWS, 1)
    rb.values[:] = old_values.reshape(ROWS, 1)
    rb.advantages[:] = advantages.reshape(ROWS, 1)
    rb.returns[:] = returns.reshape(ROWS, 1)
    rb.pos, rb.full = ROWS, True
    before = named(model, "data")
    captured: Dict[str, Any] = {}
    step = policy.optimizer.step

    def capture(*args: Any, **kwargs: Any) -> Any:
        captured["grad"] = named(model, "grad")
        grads = [p.grad.reshape(-1) for p in policy.parameters()]
        captured["clipped_norm"] = float(th.linalg.vector_norm(th.cat(grads)))
        return step(*args, **kwargs)

    policy.optimizer.step = capture
    clip = th.nn.utils.clip_grad_norm_

    def clip_and_record(params: Any, max_norm: float, *args: Any, **kwargs: Any) -> Any:
        norm = clip(params, max_norm, *args, **kwargs)
        captured["grad_norm"] = float(norm)
        return norm

    th.nn.utils.clip_grad_norm_ = clip_and_record
    try:
        model.train()
    finally:
        th.nn.utils.clip_grad_norm_ = clip
    logged = {k.split("/", 1)[1]: float(v) for k, v in model.logger.name_to_value.items()
              if k.startswith("train/")}
    return {
        "algo": algo,
        "env_id": env_id,
        "hyperparameters": hyper,
        "rows": ROWS,
        "obs": obs.reshape(-1).tolist(),
        "actions": actions.reshape(-1).tolist(),
        "old_log_probs": old_logp.tolist(),
        "old_values": old_values.tolist(),
        "advantages": advantages.tolist(),
        "returns": returns.tolist(),
        "params_before": before,
        "grad_after_clip": captured["grad"],
        "grad_norm": captured["grad_norm"],
        "params_after": named(model, "data"),
        "logged": logged,
    }


def main() -> None:
    th.set_num_threads(1)
    cases = [record("ppo", "CartPole-v1", 1), record("ppo", "Pendulum-v1", 2),
             record("a2c", "CartPole-v1", 3), record("a2c", "Pendulum-v1", 4)]
    doc = {
        "generated_by": "scripts/record_sb3_updates.py",
        "versions": {"stable_baselines3": stable_baselines3.__version__,
                     "torch": th.__version__, "numpy": np.__version__},
        "cases": cases,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(doc, indent=None) + "\n")
    print(f"wrote {OUT} ({len(cases)} cases)")


if __name__ == "__main__":
    main()

"""rlforge on Ray (needs ``ray[tune]``): Ray Tune trainables for every algorithm.

:func:`trainable` returns a Tune function trainable that trains one rlforge model per
trial in Rust (the GIL released, so Ray's own threads keep running), in iterations of
``iteration_steps`` env steps. After each iteration it evaluates the policy
(:func:`rlforge.evaluate_policy`, deterministic, ``eval_episodes`` episodes from
``eval_seed``) and reports ``eval_mean``, ``eval_std``, ``timesteps`` and the trial's
hyperparameters to Tune, with an rlforge checkpoint (the file ``model.safetensors`` that
``rlforge eval`` and :meth:`rlforge.PPO.load` read) as the Tune checkpoint.

* **Resume.** A trial that fails or is killed restarts from its last checkpoint and
  continues bit-identically: each iteration is a ``learn`` call continuing from the
  previous iteration's full state, so the restarted trial runs exactly the iterations the
  uninterrupted one would (tested).
* **Schedulers.** ASHA stops trials on the reported metric. PBT restores a trial from
  another's checkpoint with mutated hyperparameters: the trainable loads the checkpoint and
  applies the hyperparameters that differ from the ones it was saved with
  (:meth:`rlforge.PPO.load`'s ``**hyperparameters``), so e.g. ``learning_rate`` can mutate;
  the env, the network and the number of envs cannot (a clear ``ValueError``).
* **Seeds.** ``"seed"`` in the trial's config seeds the model (default 0); the rest of the
  config are hyperparameters in the Rust config's vocabulary (``rlforge presets --show``).

This module is not imported by ``import rlforge``: Ray stays optional.

Example (a local Ray; see ``docs/distributed.md`` for a cluster)::

    from ray import tune
    import rlforge.ray

    tuner = tune.Tuner(
        rlforge.ray.trainable("ppo", "CartPole-v1", total_timesteps=50_000),
        param_space={"learning_rate": tune.grid_search([3e-4, 1e-3]), "seed": 0},
        tune_config=tune.TuneConfig(metric="eval_mean", mode="max"),
    )
    best = tuner.fit().get_best_result()
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any, Callable, Dict, Optional, Type

from rlforge.agents import A2C, A3C, PPO, REINFORCE, ActorCritic, BaseAlgorithm, evaluate_policy

#: The algorithms by their Rust names.
ALGORITHMS: Dict[str, Type[BaseAlgorithm]] = {
    cls.algorithm: cls for cls in (PPO, A2C, A3C, REINFORCE, ActorCritic)
}

#: File names inside a Tune checkpoint.
MODEL_FILE = "model.safetensors"
STATE_FILE = "rlforge_tune.json"


def _positive(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"invalid {name} = {value!r}: expected an int >= 1")
    return value


def trainable(
    algo: str,
    env: str = "CartPole-v1",
    *,
    total_timesteps: int = 100_000,
    iteration_steps: int = 10_000,
    eval_episodes: int = 10,
    eval_seed: int = 10_000,
    **fixed: Any,
) -> Callable[[Dict[str, Any]], None]:
    """A Ray Tune function trainable that trains ``algo`` on the registered env ``env``.

    Args:
        algo: ``"ppo"``, ``"a2c"``, ``"a3c"``, ``"reinforce"`` or ``"actor_critic"``.
        env: a registry id (each trial builds its envs in Rust).
        total_timesteps: env steps per trial.
        iteration_steps: env steps between two reports (and checkpoints).
        eval_episodes: deterministic evaluation episodes per report.
        eval_seed: seed of the first evaluation reset.
        fixed: hyperparameters for every trial (the trial's config overrides them).

    Raises:
        ValueError: an unknown algorithm or a bad budget (before any trial starts).
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"invalid algo = {algo!r}: expected one of {sorted(ALGORITHMS)}")
    cls = ALGORITHMS[algo]
    total = _positive("total_timesteps", total_timesteps)
    chunk = _positive("iteration_steps", iteration_steps)
    episodes = _positive("eval_episodes", eval_episodes)

    def train_rlforge(config: Dict[str, Any]) -> None:
        from ray import tune

        params = {**fixed, **config}
        seed = int(params.pop("seed", 0))
        iteration = 0
        checkpoint = tune.get_checkpoint()
        model: Optional[BaseAlgorithm] = None
        if checkpoint is not None:
            with checkpoint.as_directory() as d:
                with open(os.path.join(d, STATE_FILE)) as f:
                    state = json.load(f)
                # Only what changed since the save (PBT's mutations): the rest is the state.
                changed = {k: v for k, v in params.items() if state["params"].get(k) != v}
                model = cls.load(os.path.join(d, MODEL_FILE), **changed)
                iteration = int(state["iteration"])
        else:
            model = cls("MlpPolicy", env, seed=seed, **params)
        while model.num_timesteps < total:
            model.learn(min(chunk, total - model.num_timesteps))
            iteration += 1
            mean, std = evaluate_policy(model, env, n_eval_episodes=episodes, seed=eval_seed)
            metrics: Dict[str, Any] = {
                "eval_mean": float(mean),
                "eval_std": float(std),
                "timesteps": model.num_timesteps,
                "iteration": iteration,
            }
            metrics.update(
                {k: v for k, v in params.items() if isinstance(v, (int, float, str, bool))}
            )
            with tempfile.TemporaryDirectory() as d:
                model.save(os.path.join(d, MODEL_FILE))
                with open(os.path.join(d, STATE_FILE), "w") as f:
                    json.dump(
                        {"algo": algo, "iteration": iteration, "seed": seed, "params": params}, f
                    )
                tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(d))

    train_rlforge.__name__ = f"rlforge_{algo}_{env}".replace("-", "_")
    return train_rlforge


def load_checkpoint(checkpoint: Any, env: Any = None) -> BaseAlgorithm:
    """The rlforge model in a Tune checkpoint written by a :func:`trainable` (e.g.
    ``result.checkpoint`` of ``tuner.fit().get_best_result()``), as its algorithm's class."""
    with checkpoint.as_directory() as d:
        with open(os.path.join(d, STATE_FILE)) as f:
            state = json.load(f)
        return ALGORITHMS[state["algo"]].load(os.path.join(d, MODEL_FILE), env=env)

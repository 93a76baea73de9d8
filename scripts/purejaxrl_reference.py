#!/usr/bin/env python3
"""PureJaxRL's PPO on gymnax CartPole-v1, timed on this machine: the peer figure behind
rlforge's throughput goal for the 4 envs x 128 steps, 4 epochs x 4 minibatches setting.

Where it comes from
-------------------
The training function is PureJaxRL's ``purejaxrl/ppo.py`` (Chris Lu, github.com/luchris429/
purejaxrl, Apache-2.0, read at commit 146b4856): the same ``ActorCritic`` (two separate 64-unit
tanh MLPs, orthogonal init sqrt(2) / 0.01 for the logits / 1.0 for the value, zero biases,
``distrax.Categorical``), the same ``make_train(config)(rng)`` with the whole run as one
``jax.lax.scan`` of updates (inside: a ``scan`` over 128 env steps of ``vmap``-ed ``env.step``,
a reversed GAE ``scan`` with ``unroll=16``, a ``scan`` over 4 epochs, each a random permutation
of the 512-sample batch and a ``scan`` over 4 minibatches of clipped-surrogate + clipped-value
+ entropy loss), Adam (eps 1e-5) behind global-norm clipping 0.5, LR 2.5e-4 annealed linearly
per update, and the same config values as its ``__main__``. The wrappers are gymnax's own
``gymnax.wrappers.purerl`` ``FlattenObservationWrapper`` and ``LogWrapper``, which are
PureJaxRL's ``wrappers.py`` classes minus the ``timestep`` counter that only its DEBUG print
reads. The code is restated here (same operations in the same order, names kept), not pasted.

What is changed
---------------
Only the harness: a command line, AOT compile timing, repeated timed calls of the compiled
function with ``block_until_ready()``, JSON output, and an optional ``jax.vmap`` over seeds as
in PureJaxRL's README (``jax.jit(jax.vmap(make_train(config)))(rngs)``). ``DEBUG`` is off (it
would add a host callback per update; PureJaxRL's ``__main__`` turns it on to print returns).

Versions: gymnax must be 0.0.x (0.0.9 here): gymnax 1.0 changed ``step`` to return
``terminated`` and ``truncated`` separately, which PureJaxRL's code does not expect. Measured
with jax/jaxlib 0.10.2, flax 0.12.8, optax 0.2.9, distrax 0.1.9, chex 0.1.92, gymnax 0.0.9::

    python3 -m venv /work/venv-jax
    /work/venv-jax/bin/pip install "jax[cpu]" flax optax distrax "gymnax==0.0.9"

Usage
-----
``python scripts/purejaxrl_reference.py [--timesteps 500000] [--seeds 1] [--repeat 3]``
prints one JSON line for the compile (trace + lower + XLA compile, then the first run of the
compiled function) and one per repeat: wall seconds, steps/s = seeds * timesteps / wall,
steps per process CPU-second, and the final mean episode return. ``--seeds K`` with K > 1
runs the vmapped version (K independent seeds in one call). Single-threaded XLA, as used for
the comparison with rlforge::

    XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" \\
        taskset -c 0 python scripts/purejaxrl_reference.py
"""

import argparse
import json
import os
import time
from typing import NamedTuple, Sequence

import distrax
import flax.linen as nn
import gymnax
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax.linen.initializers import constant, orthogonal
from flax.training.train_state import TrainState
from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper

# PureJaxRL ppo.py __main__ config (DEBUG off: see the module docstring).
CONFIG = {
    "LR": 2.5e-4,
    "NUM_ENVS": 4,
    "NUM_STEPS": 128,
    "TOTAL_TIMESTEPS": 5e5,
    "UPDATE_EPOCHS": 4,
    "NUM_MINIBATCHES": 4,
    "GAMMA": 0.99,
    "GAE_LAMBDA": 0.95,
    "CLIP_EPS": 0.2,
    "ENT_COEF": 0.01,
    "VF_COEF": 0.5,
    "MAX_GRAD_NORM": 0.5,
    "ACTIVATION": "tanh",
    "ENV_NAME": "CartPole-v1",
    "ANNEAL_LR": True,
    "DEBUG": False,
}


class ActorCritic(nn.Module):
    """Separate actor and critic MLPs, 64-64 units each (PureJaxRL's ActorCritic)."""

    action_dim: Sequence[int]
    activation: str = "tanh"

    @nn.compact
    def __call__(self, x):
        act = nn.relu if self.activation == "relu" else nn.tanh

        def dense(features, scale):
            return nn.Dense(
                features, kernel_init=orthogonal(scale), bias_init=constant(0.0)
            )

        h = act(dense(64, np.sqrt(2))(x))
        h = act(dense(64, np.sqrt(2))(h))
        logits = dense(self.action_dim, 0.01)(h)
        pi = distrax.Categorical(logits=logits)

        v = act(dense(64, np.sqrt(2))(x))
        v = act(dense(64, np.sqrt(2))(v))
        v = dense(1, 1.0)(v)
        return pi, jnp.squeeze(v, axis=-1)


class Transition(NamedTuple):
    done: jnp.ndarray
    action: jnp.ndarray
    value: jnp.ndarray
    reward: jnp.ndarray
    log_prob: jnp.ndarray
    obs: jnp.ndarray
    info: jnp.ndarray


def make_train(config):
    """Returns ``train(rng) -> {"runner_state", "metrics"}``, PureJaxRL's PPO as one function."""
    config["NUM_UPDATES"] = (
        config["TOTAL_TIMESTEPS"] // config["NUM_STEPS"] // config["NUM_ENVS"]
    )
    config["MINIBATCH_SIZE"] = (
        config["NUM_ENVS"] * config["NUM_STEPS"] // config["NUM_MINIBATCHES"]
    )
    env, env_params = gymnax.make(config["ENV_NAME"])
    env = LogWrapper(FlattenObservationWrapper(env))

    def linear_schedule(count):
        # `count` is the optimizer step; one update is NUM_MINIBATCHES * UPDATE_EPOCHS steps.
        updates_done = count // (config["NUM_MINIBATCHES"] * config["UPDATE_EPOCHS"])
        return config["LR"] * (1.0 - updates_done / config["NUM_UPDATES"])

    def train(rng):
        # INIT NETWORK
        network = ActorCritic(
            env.action_space(env_params).n, activation=config["ACTIVATION"]
        )
        rng, _rng = jax.random.split(rng)
        network_params = network.init(
            _rng, jnp.zeros(env.observation_space(env_params).shape)
        )
        lr = linear_schedule if config["ANNEAL_LR"] else config["LR"]
        tx = optax.chain(
            optax.clip_by_global_norm(config["MAX_GRAD_NORM"]),
            optax.adam(learning_rate=lr, eps=1e-5),
        )
        train_state = TrainState.create(
            apply_fn=network.apply, params=network_params, tx=tx
        )

        # INIT ENV
        rng, _rng = jax.random.split(rng)
        reset_rng = jax.random.split(_rng, config["NUM_ENVS"])
        obsv, env_state = jax.vmap(env.reset, in_axes=(0, None))(reset_rng, env_params)

        # TRAIN LOOP
        def _update_step(runner_state, unused):
            # COLLECT TRAJECTORIES
            def _env_step(runner_state, unused):
                train_state, env_state, last_obs, rng = runner_state
                rng, _rng = jax.random.split(rng)
                pi, value = network.apply(train_state.params, last_obs)
                action = pi.sample(seed=_rng)
                log_prob = pi.log_prob(action)

                rng, _rng = jax.random.split(rng)
                rng_step = jax.random.split(_rng, config["NUM_ENVS"])
                obsv, env_state, reward, done, info = jax.vmap(
                    env.step, in_axes=(0, 0, 0, None)
                )(rng_step, env_state, action, env_params)
                transition = Transition(
                    done, action, value, reward, log_prob, last_obs, info
                )
                return (train_state, env_state, obsv, rng), transition

            runner_state, traj_batch = jax.lax.scan(
                _env_step, runner_state, None, config["NUM_STEPS"]
            )

            # CALCULATE ADVANTAGE
            train_state, env_state, last_obs, rng = runner_state
            _, last_val = network.apply(train_state.params, last_obs)

            def _calculate_gae(traj_batch, last_val):
                def _get_advantages(gae_and_next_value, transition):
                    gae, next_value = gae_and_next_value
                    not_done = 1 - transition.done
                    delta = (
                        transition.reward
                        + config["GAMMA"] * next_value * not_done
                        - transition.value
                    )
                    gae = delta + config["GAMMA"] * config["GAE_LAMBDA"] * not_done * gae
                    return (gae, transition.value), gae

                _, advantages = jax.lax.scan(
                    _get_advantages,
                    (jnp.zeros_like(last_val), last_val),
                    traj_batch,
                    reverse=True,
                    unroll=16,
                )
                return advantages, advantages + traj_batch.value

            advantages, targets = _calculate_gae(traj_batch, last_val)

            # UPDATE NETWORK
            def _update_epoch(update_state, unused):
                def _update_minbatch(train_state, batch_info):
                    traj_batch, advantages, targets = batch_info

                    def _loss_fn(params, traj_batch, gae, targets):
                        pi, value = network.apply(params, traj_batch.obs)
                        log_prob = pi.log_prob(traj_batch.action)

                        # Clipped value loss.
                        eps = config["CLIP_EPS"]
                        value_pred_clipped = traj_batch.value + (
                            value - traj_batch.value
                        ).clip(-eps, eps)
                        value_loss = 0.5 * jnp.maximum(
                            jnp.square(value - targets),
                            jnp.square(value_pred_clipped - targets),
                        ).mean()

                        # Clipped surrogate on per-minibatch normalized advantages.
                        ratio = jnp.exp(log_prob - traj_batch.log_prob)
                        gae = (gae - gae.mean()) / (gae.std() + 1e-8)
                        loss_actor = -jnp.minimum(
                            ratio * gae, jnp.clip(ratio, 1.0 - eps, 1.0 + eps) * gae
                        ).mean()
                        entropy = pi.entropy().mean()

                        total_loss = (
                            loss_actor
                            + config["VF_COEF"] * value_loss
                            - config["ENT_COEF"] * entropy
                        )
                        return total_loss, (value_loss, loss_actor, entropy)

                    grad_fn = jax.value_and_grad(_loss_fn, has_aux=True)
                    total_loss, grads = grad_fn(
                        train_state.params, traj_batch, advantages, targets
                    )
                    return train_state.apply_gradients(grads=grads), total_loss

                train_state, traj_batch, advantages, targets, rng = update_state
                rng, _rng = jax.random.split(rng)
                batch_size = config["MINIBATCH_SIZE"] * config["NUM_MINIBATCHES"]
                assert batch_size == config["NUM_STEPS"] * config["NUM_ENVS"]
                permutation = jax.random.permutation(_rng, batch_size)
                batch = jax.tree_util.tree_map(
                    lambda x: x.reshape((batch_size,) + x.shape[2:]),
                    (traj_batch, advantages, targets),
                )
                shuffled = jax.tree_util.tree_map(
                    lambda x: jnp.take(x, permutation, axis=0), batch
                )
                minibatches = jax.tree_util.tree_map(
                    lambda x: jnp.reshape(
                        x, [config["NUM_MINIBATCHES"], -1] + list(x.shape[1:])
                    ),
                    shuffled,
                )
                train_state, total_loss = jax.lax.scan(
                    _update_minbatch, train_state, minibatches
                )
                return (train_state, traj_batch, advantages, targets, rng), total_loss

            update_state = (train_state, traj_batch, advantages, targets, rng)
            update_state, loss_info = jax.lax.scan(
                _update_epoch, update_state, None, config["UPDATE_EPOCHS"]
            )
            train_state, rng = update_state[0], update_state[-1]
            return (train_state, env_state, last_obs, rng), traj_batch.info

        rng, _rng = jax.random.split(rng)
        runner_state = (train_state, env_state, obsv, _rng)
        runner_state, metric = jax.lax.scan(
            _update_step, runner_state, None, config["NUM_UPDATES"]
        )
        return {"runner_state": runner_state, "metrics": metric}

    return train


# ---------------------------------------------------------------------------------------
# Timing harness (not part of PureJaxRL).


def final_returns(metrics):
    """(mean of `returned_episode_returns` over the last update, as PureJaxRL's notebooks
    plot it, averaged over seeds; mean return of the episodes that ended in the last 10
    updates)."""
    r = np.asarray(metrics["returned_episode_returns"])
    ended = np.asarray(metrics["returned_episode"])
    # Shapes: (updates, steps, envs), with a leading seed axis when vmapped.
    last = float(r[..., -1, :, :].mean())
    tail_r, tail_e = r[..., -10:, :, :], ended[..., -10:, :, :]
    tail = float(tail_r[tail_e].mean()) if tail_e.any() else float("nan")
    return last, tail


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--timesteps", type=float, default=CONFIG["TOTAL_TIMESTEPS"])
    p.add_argument("--seeds", type=int, default=1, help=">1: jax.vmap over seeds")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--seed", type=int, default=30, help="PureJaxRL's PRNGKey(30)")
    p.add_argument("--label", default="", help="free text copied into every line")
    args = p.parse_args()

    config = dict(CONFIG, TOTAL_TIMESTEPS=args.timesteps)
    train = make_train(config)
    steps_per_seed = int(config["NUM_UPDATES"] * config["NUM_STEPS"] * config["NUM_ENVS"])
    if args.seeds > 1:
        fn = jax.jit(jax.vmap(train))
        key_of = lambda s: jax.random.split(jax.random.PRNGKey(s), args.seeds)  # noqa: E731
    else:
        fn = jax.jit(train)
        key_of = jax.random.PRNGKey
    steps = steps_per_seed * args.seeds
    common = {
        "label": args.label,
        "seeds": args.seeds,
        "timesteps": steps,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "cpus": sorted(os.sched_getaffinity(0)),
        "jax": jax.__version__,
    }

    def emit(**kw):
        print(json.dumps({"minute": time.strftime("%H:%M"), **common, **kw}), flush=True)

    # Compile: trace + lower + XLA compile (AOT), then the first run of the executable.
    key = key_of(args.seed)
    t0, c0 = time.perf_counter(), time.process_time()
    compiled = fn.lower(key).compile()
    compile_s, compile_cpu = time.perf_counter() - t0, time.process_time() - c0
    t1 = time.perf_counter()
    out = compiled(key)
    jax.block_until_ready(out)
    first_run_s = time.perf_counter() - t1
    emit(
        phase="compile",
        compile_s=round(compile_s, 3),
        compile_cpu_s=round(compile_cpu, 3),
        first_run_s=round(first_run_s, 3),
        first_call_s=round(compile_s + first_run_s, 3),
    )

    for r in range(args.repeat):
        key = key_of(args.seed + 1 + r)
        t0, c0 = time.perf_counter(), time.process_time()
        out = compiled(key)
        jax.block_until_ready(out)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        last, tail = final_returns(out["metrics"])
        emit(
            phase="run",
            repeat=r,
            seed=args.seed + 1 + r,
            wall_s=round(wall, 3),
            cpu_s=round(cpu, 3),
            steps_per_s=round(steps / wall),
            steps_per_cpu_s=round(steps / cpu) if cpu > 0 else None,
            final_mean_return=round(last, 1),
            last10_updates_episode_return=round(tail, 1),
        )


if __name__ == "__main__":
    main()

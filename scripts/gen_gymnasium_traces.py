#!/usr/bin/env python3
"""Record reference trajectories of Gymnasium's classic-control environments.

The traces under tests/data/gymnasium/ are the ground truth that rlforge-envs is tested
against (crates/rlforge-envs/tests/gymnasium_traces.rs). Regenerate them with

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install "gymnasium>=1,<2" numpy
    /tmp/venv/bin/python scripts/gen_gymnasium_traces.py

How an episode is recorded
--------------------------
* The environment is built with ``gymnasium.make(id)``, so the registry's ``TimeLimit``
  wrapper is present and truncation appears in the trace (e.g. Pendulum truncates at 200).
* After ``env.reset(seed=0)`` the initial state is overwritten through
  ``env.unwrapped.state``: our reset draws come from rlforge's own RNG, so the trace fixes
  the start state instead. Each episode documents its start state in ``name``/``why``.
  The start state is stored with the dtype Gymnasium's own ``reset`` would give it
  (float64 everywhere, except Acrobot whose reset casts to float32); the values themselves
  are chosen below (hand-picked edge cases plus draws from a fixed numpy seed).
* Actions are drawn from ``numpy.random.default_rng(<seed in the file>)`` (or come from a
  simple documented controller, to reach the goal / the time limit), and are written into
  the trace. Continuous actions are float32 (as ``action_space.sample()`` gives) and include
  values outside the action bounds, to test clipping.
* Every step records the full internal state after the step (``states[t + 1]``;
  ``states[0]`` is the start state, so ``states[t]`` is the state *before* step t), the
  float32 observation, the reward, and the terminated/truncated flags. An episode stops at
  the first terminated or truncated step (stepping past termination is undefined in gym).

Besides whole episodes, every file has ``single_steps``: independent one-step cases from
random states over a wide range (beyond the reset distribution, including walls, clips and
wrap-arounds), each run on a freshly reset ``env.unwrapped``. For MountainCarContinuous
these include float32 start states (Gymnasium stores the state as float32 after the first
step) and values next to the float32 roundings of the walls, speed limit and goal, since
NumPy 2's float32/Python-float promotion decides those comparisons.

Number format: every float is written with ``float.hex()`` (trailing zero hex digits of the
mantissa stripped), so the files are exact; float32 values are widened to float64 exactly
before being written. Flags are 0/1.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import tempfile

import gymnasium as gym
import numpy as np

OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data", "gymnasium")

HEX_TRAILING = re.compile(r"^(-?0x[01])\.?([0-9a-f]*?)0*p")


def hx(x) -> str:
    """Exact, compact hex form of a float (float32 values are widened exactly)."""
    s = float(x).hex()
    # '0x1.8000000000000p+1' -> '0x1.8p+1'; '0x1.0000000000000p+0' -> '0x1p+0'
    m = HEX_TRAILING.match(s)
    if m is None:  # inf / nan never occur in these traces
        return s
    head, frac = m.group(1), m.group(2)
    rest = s[m.end() - 1 :]
    return f"{head}.{frac}{rest}" if frac else f"{head}{rest}"


def state_of(env_id: str, unwrapped) -> list[float]:
    """The full internal state as a list of Python floats (exact widening)."""
    st = unwrapped.state
    return [float(v) for v in st]


def run_episode(env_id: str, name: str, why: str, initial_state, policy, action_seed: int | None):
    """Run one episode from `initial_state` with actions from `policy(rng, state, t)`."""
    env = gym.make(env_id)
    env.reset(seed=0)
    env.unwrapped.state = initial_state
    dtype = str(np.asarray(initial_state).dtype)
    rng = np.random.default_rng(action_seed) if action_seed is not None else None
    states = [[hx(v) for v in state_of(env_id, env.unwrapped)]]
    actions, obs_l, rewards, term_l, trunc_l = [], [], [], [], []
    t = 0
    while True:
        action = policy(rng, env.unwrapped.state, t)
        obs, reward, terminated, truncated, _ = env.step(action)
        if isinstance(action, np.ndarray):
            assert action.dtype == np.float32 and action.shape == (1,)
            actions.append(hx(action[0]))
        else:
            actions.append(int(action))
        states.append([hx(v) for v in state_of(env_id, env.unwrapped)])
        assert obs.dtype == np.float32
        obs_l.append([hx(v) for v in obs])
        rewards.append(hx(reward))
        term_l.append(int(bool(terminated)))
        trunc_l.append(int(bool(truncated)))
        t += 1
        if terminated or truncated:
            break
    env.close()
    ep = {
        "name": name,
        "why": why,
        "initial_state_dtype": dtype,
        "action_seed": action_seed,
        "actions": actions,
        "states": states,
        "obs": obs_l,
        "rewards": rewards,
        "terminated": term_l,
        "truncated": trunc_l,
    }
    print(f"  {env_id:26s} {name:28s} steps={t:4d} terminated={term_l[-1]} truncated={trunc_l[-1]}")
    return ep


# ---------------------------------------------------------------- policies
def discrete_random(n):
    return lambda rng, s, t: int(rng.integers(n))


def continuous_random(low, high):
    return lambda rng, s, t: np.array([rng.uniform(low, high)], dtype=np.float32)


def cartpole_balance(rng, s, t):
    # A linear state-feedback controller that keeps the pole up for the whole 500 steps.
    x, x_dot, th, th_dot = (float(v) for v in s)
    return 1 if 0.1 * x + 0.5 * x_dot + 10.0 * th + 2.0 * th_dot > 0 else 0


def mountaincar_pump(rng, s, t):
    # Push in the direction of motion: pumps energy and reaches the flag in ~100 steps.
    return 2 if float(s[1]) >= 0 else 0


def mcc_pump(rng, s, t):
    # Pump with |action| in [0.5, 2]: most actions are outside [-1, 1] and get clipped.
    mag = rng.uniform(0.5, 2.0)
    return np.array([mag if float(s[1]) >= 0 else -mag], dtype=np.float32)


def acrobot_pump(rng, s, t):
    # Torque in the direction of the second joint's velocity (energy pumping): reaches the
    # target height well within 500 steps.
    return 2 if float(s[3]) >= 0 else 0


def pendulum_random_oob(rng, s, t):
    return np.array([rng.uniform(-3.0, 3.0)], dtype=np.float32)


def pendulum_energy(rng, s, t):
    # Bang-bang energy pumping with torques beyond the +-2 bound (clipped by the env).
    th, thdot = float(s[0]), float(s[1])
    return np.array([2.5 if thdot >= 0 else -2.5], dtype=np.float32) if abs(thdot) > 1e-3 else np.array([2.5], dtype=np.float32)


# ---------------------------------------------------------------- single steps
def single_steps(env_id, n, seed, draw):
    """`n` independent steps: `draw(gen) -> (state array, action)`, each from a fresh reset."""
    gen = np.random.default_rng(seed)
    env = gym.make(env_id).unwrapped
    out = {"seed": seed, "dtypes": [], "states": [], "actions": [], "next_states": [], "obs": [],
           "rewards": [], "terminated": []}
    for i in range(n):
        env.reset(seed=i)
        state, action = draw(gen)
        env.unwrapped.state = state
        out["dtypes"].append(str(np.asarray(state).dtype))
        out["states"].append([hx(v) for v in np.asarray(state)])
        obs, reward, terminated, truncated, _ = env.step(action)
        assert not truncated
        out["actions"].append(hx(action[0]) if isinstance(action, np.ndarray) else int(action))
        out["next_states"].append([hx(float(v)) for v in env.state])
        out["obs"].append([hx(v) for v in obs])
        out["rewards"].append(hx(reward))
        out["terminated"].append(int(bool(terminated)))
    env.close()
    print(f"  {env_id:26s} {n} single steps")
    return out


def f32(x):
    return float(np.float32(x))


def draw_cartpole(gen):
    st = gen.uniform([-2.5, -3.0, -0.25, -3.5], [2.5, 3.0, 0.25, 3.5])
    return st, int(gen.integers(2))


def draw_mountaincar(gen):
    if gen.random() < 0.2:  # at/next to the walls, the goal and the speed limit
        p = float(gen.choice([-1.2, -1.19, 0.5, 0.6, 0.499]))
        v = float(gen.choice([-0.07, 0.07, 0.0, -0.0699]))
    else:
        p, v = gen.uniform(-1.25, 0.65), gen.uniform(-0.08, 0.08)
    return np.array([p, v]), int(gen.integers(3))


def draw_mcc(gen):
    mode = int(gen.integers(4))
    if mode == 0:  # float64 state, as right after reset
        st = np.array([gen.uniform(-1.25, 0.65), gen.uniform(-0.08, 0.08)])
    elif mode == 1:  # float32 state, as after any step
        st = np.array([gen.uniform(-1.25, 0.65), gen.uniform(-0.08, 0.08)], dtype=np.float32)
    elif mode == 2:  # float32 state next to the left wall, moving left
        st = np.array([f32(-1.2) + int(gen.integers(-3, 4)) * 1.2e-7, -0.01], dtype=np.float32)
    else:  # next to the goal / right wall / speed limit, either dtype
        p = float(gen.choice([0.45, 0.6, f32(0.45), f32(0.6)])) + gen.uniform(-1e-6, 1e-6)
        v = float(gen.choice([0.07, -0.07, f32(0.07)])) + gen.uniform(-2e-7, 2e-7)
        st = np.array([p, v], dtype=np.float32 if gen.random() < 0.5 else np.float64)
    a = float(gen.choice([gen.uniform(-1.5, 1.5), -1.0, 1.0, gen.uniform(-1.0, 1.0)]))
    return st, np.array([a], dtype=np.float32)


def draw_acrobot(gen):
    st = gen.uniform([-np.pi, -np.pi, -4 * np.pi, -9 * np.pi], [np.pi, np.pi, 4 * np.pi, 9 * np.pi])
    return st, int(gen.integers(3))


def draw_pendulum(gen):
    st = gen.uniform([-20.0, -8.0], [20.0, 8.0])
    a = float(gen.choice([gen.uniform(-3.0, 3.0), 2.0, -2.0, gen.uniform(-2.0, 2.0)]))
    return st, np.array([a], dtype=np.float32)


# ---------------------------------------------------------------- episode lists
def cartpole_episodes():
    gen = np.random.default_rng(1001)
    eps = []
    eps.append(run_episode("CartPole-v1", "zero_state_random", "start at rest, upright; random actions",
                           np.zeros(4), discrete_random(2), 11))
    for k in range(3):
        st = gen.uniform(-0.05, 0.05, size=4)
        eps.append(run_episode("CartPole-v1", f"reset_range_random_{k}",
                               "start drawn from Gymnasium's reset range U(-0.05, 0.05)^4 (numpy seed 1001)",
                               st, discrete_random(2), 12 + k))
    eps.append(run_episode("CartPole-v1", "x_threshold", "cart near +2.4 moving right: terminates on x",
                           np.array([2.3, 0.9, 0.01, -0.05]), discrete_random(2), 20))
    eps.append(run_episode("CartPole-v1", "theta_threshold", "pole near -12 deg falling: terminates on theta",
                           np.array([-0.3, -0.2, -0.19, -0.4]), discrete_random(2), 21))
    eps.append(run_episode("CartPole-v1", "large_velocities", "large velocities, cart off-centre",
                           np.array([-1.7, 1.6, 0.12, -2.1]), discrete_random(2), 22))
    eps.append(run_episode("CartPole-v1", "balance_controller_truncation",
                           "linear controller 0.1x+0.5x'+10th+2th'>0 balances until the 500-step TimeLimit",
                           np.array([0.01, -0.02, 0.03, 0.04]), cartpole_balance, None))
    return eps


def mountaincar_episodes():
    gen = np.random.default_rng(2002)
    eps = []
    st = np.array([gen.uniform(-0.6, -0.4), 0.0])
    eps.append(run_episode("MountainCar-v0", "reset_range_random", "start in Gymnasium's reset range; random actions; truncates at 200",
                           st, discrete_random(3), 31))
    eps.append(run_episode("MountainCar-v0", "left_wall", "start near the left wall moving left: inelastic collision (velocity set to 0)",
                           np.array([-1.15, -0.06]), discrete_random(3), 32))
    eps.append(run_episode("MountainCar-v0", "pump_to_goal", "energy pumping (push along velocity) reaches position >= 0.5",
                           np.array([-0.5234, 0.0]), mountaincar_pump, None))
    eps.append(run_episode("MountainCar-v0", "fast_start_pump", "start at max speed; pumping; hits the velocity clip",
                           np.array([-0.3, 0.07]), mountaincar_pump, None))
    return eps


def mcc_episodes():
    gen = np.random.default_rng(3003)
    eps = []
    st = np.array([gen.uniform(-0.6, -0.4), 0.0])
    eps.append(run_episode("MountainCarContinuous-v0", "reset_range_random_oob",
                           "reset-range start; actions U(-1.5, 1.5) float32 (some clipped); truncates at 999",
                           st, continuous_random(-1.5, 1.5), 41))
    eps.append(run_episode("MountainCarContinuous-v0", "left_wall", "near the left wall moving left; pumping with clipped actions",
                           np.array([-1.18, -0.065]), mcc_pump, 42))
    eps.append(run_episode("MountainCarContinuous-v0", "pump_to_goal", "pumping with |a| in [0.5, 2] reaches position >= 0.45 (+100 reward)",
                           np.array([-0.45, 0.0]), mcc_pump, 43))
    return eps


def acrobot_episodes():
    gen = np.random.default_rng(4004)
    eps = []
    for k in range(2):
        st = gen.uniform(-0.1, 0.1, size=4).astype(np.float32)
        eps.append(run_episode("Acrobot-v1", f"reset_range_random_{k}",
                               "start from Gymnasium's reset range U(-0.1, 0.1)^4 cast to float32; random actions; truncates at 500",
                               st, discrete_random(3), 51 + k))
    eps.append(run_episode("Acrobot-v1", "pump_to_goal", "energy pumping (torque along dtheta2) reaches the target height",
                           gen.uniform(-0.1, 0.1, size=4).astype(np.float32), acrobot_pump, None))
    eps.append(run_episode("Acrobot-v1", "fast_wrapping", "large angles and velocities: exercises wrap() and the velocity bounds",
                           np.array([3.0, -3.1, 12.0, -27.0], dtype=np.float32), discrete_random(3), 53))
    return eps


def pendulum_episodes():
    gen = np.random.default_rng(5005)
    eps = []
    for k in range(2):
        st = gen.uniform(low=[-np.pi, -1.0], high=[np.pi, 1.0])
        eps.append(run_episode("Pendulum-v1", f"reset_range_random_oob_{k}",
                               "start from Gymnasium's reset range; actions U(-3, 3) float32 (clipped to +-2); truncates at 200",
                               st, pendulum_random_oob, 61 + k))
    eps.append(run_episode("Pendulum-v1", "energy_pump_speed_clip", "bang-bang torque 2.5 (clipped) spins the pendulum up to the speed clip",
                           np.array([np.pi - 0.3, 0.5]), pendulum_energy, None))
    eps.append(run_episode("Pendulum-v1", "wound_up_angle", "angle far outside [-pi, pi] (angle_normalize) and fast",
                           np.array([13.7, -7.5]), pendulum_random_oob, 63))
    return eps


ENVS = {
    "CartPole-v1": ("cartpole", ["x", "x_dot", "theta", "theta_dot"], cartpole_episodes, (400, 1101, draw_cartpole)),
    "MountainCar-v0": ("mountain_car", ["position", "velocity"], mountaincar_episodes, (400, 2102, draw_mountaincar)),
    "MountainCarContinuous-v0": ("mountain_car_continuous", ["position", "velocity"], mcc_episodes, (800, 3103, draw_mcc)),
    "Acrobot-v1": ("acrobot", ["theta1", "theta2", "dtheta1", "dtheta2"], acrobot_episodes, (300, 4104, draw_acrobot)),
    "Pendulum-v1": ("pendulum", ["theta", "theta_dot"], pendulum_episodes, (400, 5105, draw_pendulum)),
}


def write_atomic(path: str, text: str) -> None:
    d = os.path.dirname(path)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=".json")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def space_doc(space) -> dict:
    """A Box as exact float32 bounds, a Discrete as its size."""
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    assert isinstance(space, gym.spaces.Box)
    return {"type": "Box", "dtype": str(space.dtype), "shape": list(space.shape),
            "low": [hx(v) for v in space.low.ravel()], "high": [hx(v) for v in space.high.ravel()]}


def main() -> int:
    if not gym.__version__.startswith("1."):
        print(f"expected Gymnasium 1.x, found {gym.__version__}", file=sys.stderr)
        return 1
    os.makedirs(OUT_DIR, exist_ok=True)
    total = 0
    for env_id, (stem, fields, make_eps, (n_single, single_seed, draw)) in ENVS.items():
        spec = gym.spec(env_id)
        doc = {
            "env_id": env_id,
            "gymnasium_version": gym.__version__,
            "numpy_version": np.__version__,
            "python_version": sys.version.split()[0],
            "generator": "scripts/gen_gymnasium_traces.py",
            "max_episode_steps": spec.max_episode_steps,
            "reward_threshold": spec.reward_threshold,
            "observation_space": space_doc(gym.make(env_id).observation_space),
            "action_space": space_doc(gym.make(env_id).action_space),
            "state_fields": fields,
            "format": "states[0] = start state, states[t+1] = state after step t; obs/rewards/flags per step; floats as float.hex()",
            "episodes": make_eps(),
            "single_steps": single_steps(env_id, n_single, single_seed, draw),
        }
        text = json.dumps(doc, separators=(",", ":")) + "\n"
        path = os.path.join(OUT_DIR, f"{stem}.json")
        write_atomic(path, text)
        total += len(text)
        print(f"wrote {path} ({len(text)} bytes)")
    print(f"total {total} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())

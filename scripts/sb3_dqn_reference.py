"""SB3 DQN with rl-baselines3-zoo's hyperparameters, timed (torch on 1 thread), for the side-by-side
figures in README: `python scripts/sb3_dqn_reference.py SEED [ENV] [STEPS]`.
"""
import sys, time, torch
torch.set_num_threads(1)
import gymnasium as gym
from stable_baselines3 import DQN
from stable_baselines3.common.evaluation import evaluate_policy
seed = int(sys.argv[1]); env_id = sys.argv[2] if len(sys.argv) > 2 else "CartPole-v1"
zoo = {
 "CartPole-v1": dict(n=50000, learning_rate=2.3e-3, batch_size=64, buffer_size=100000, learning_starts=1000, gamma=0.99,
    target_update_interval=10, train_freq=256, gradient_steps=128, exploration_fraction=0.16, exploration_final_eps=0.04),
 "Acrobot-v1": dict(n=100000, learning_rate=6.3e-4, batch_size=128, buffer_size=50000, learning_starts=0, gamma=0.99,
    target_update_interval=250, train_freq=4, gradient_steps=-1, exploration_fraction=0.12, exploration_final_eps=0.1),
}[env_id]
n = zoo.pop("n")
if len(sys.argv) > 3: n = int(sys.argv[3])
model = DQN("MlpPolicy", env_id, policy_kwargs=dict(net_arch=[256, 256]), seed=seed, device="cpu", **zoo)
t = time.time()
model.learn(n)
dt = time.time() - t
env = gym.make(env_id)
mean, std = evaluate_policy(model, env, n_eval_episodes=10, deterministic=True)
print(f"sb3 {env_id} seed {seed}: {model.num_timesteps} steps in {dt:.1f} s ({model.num_timesteps/dt:.0f} steps/s), grad steps {model._n_updates}, eval {mean:.1f} +- {std:.1f}", flush=True)

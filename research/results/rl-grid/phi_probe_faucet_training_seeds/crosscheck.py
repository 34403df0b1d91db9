"""One-off cross-check (issue 20): the grid's training-time diagnostics and research.phi_probe compute the same
per-episode Spearman on the same episodes. faucet-close-v3_shaped_s0_x10's 150k checkpoint, PPO's own training path
(research.ppo.make_vec_env: gym.make_vec of the id, SB3VecEnv, async workers, SB3 seeds 0-7) with
ShapingDiagnostics, learning frozen (learning rate 0) and not; then phi_probe.rollouts on layouts 0-7. PPO.load seeds
torch with the saved seed, so the frozen run and the probe draw the same stochastic actions. Output: crosscheck.txt.

Run from the repository root, which holds the ``research`` package (imported as modules, never by file path):

    PYTHONPATH=. MUJOCO_GL=egl python research/results/rl-grid/phi_probe_faucet_training_seeds/crosscheck.py
"""
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO

from research import phi_probe, ppo
from rewarding_dino_gym.hub.registry import shipped_or_path
from rewarding_dino_gym.registration import env_id
from rewarding_dino_gym.shaping.diagnostics import ShapingDiagnostics, spearman

RESULTS = Path(__file__).resolve().parents[1]

if __name__ == "__main__":
    run = "faucet-close-v3_shaped_s0_x10"
    s = json.loads((RESULTS / f"{run}.json").read_text())
    a = ppo.Args(task=s["task"], mode="shaped", seed=0, scale=s["scale"],
                 weights=str(shipped_or_path(s["weights"])), n_envs=8, vector_strategy="async",
                 out=Path("runs/crosscheck"))
    for label, frozen in (("training callback, learning frozen", True), ("training callback, learning", False)):
        env = ppo.make_vec_env(a)
        model = PPO.load(RESULTS / "checkpoints" / f"{run}.zip", env=env, device="cpu")
        if frozen:
            model.learning_rate = 0.0
            model._setup_lr_schedule()
        env.seed(0)
        cb = ShapingDiagnostics(None)
        model.learn(total_timesteps=8 * 1024, callback=cb, reset_num_timesteps=True)
        print(label, [(h["phi_spearman"], int(h["episodes"])) for h in cb.history if h["episodes"]], flush=True)
        env.close()
    envs = gym.make_vec(env_id(a.task), num_envs=8, weights=a.weights, scale=a.scale)
    model = PPO.load(RESULTS / "checkpoints" / f"{run}.zip", device="cpu")
    rhos = [spearman(e["phi"], e["reward"]) for e in phi_probe.rollouts(model, envs, 0, deterministic=False)]
    print("phi_probe.rollouts, layouts 0-7, stochastic:", np.round(rhos, 2).tolist(), "mean", float(np.mean(rhos)))
    envs.close()

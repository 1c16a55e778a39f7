"""Random legal actions on cartpole-swingup with the offline designer; print the best node."""
import gymnasium as gym

import rf_gym  # noqa: F401  (registers rf_gym/RewardDesign-v0)

env = gym.make("rf_gym/RewardDesign-v0", task="cartpole-swingup", budget=4,
               frames_per_candidate=8192)
obs, info = env.reset(seed=0)
env.action_space.seed(0)
done = False
while not done:
    action = env.action_space.sample(mask=obs["action_mask"])  # a legal (operator, node)
    obs, reward, terminated, truncated, info = env.step(action)
    done = terminated or truncated
best = env.unwrapped.tree.best()
print(f"best score {best.score:.1f} (scaled {best.scaled_score:.3f})\n{best.thought}\n{best.code}")

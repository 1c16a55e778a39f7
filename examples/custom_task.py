"""A task rf_gym does not ship (dm-control's point_mass-easy), registered and searched."""
import gymnasium as gym
import numpy as np

import agents
import envs
import rf_gym


class PointMass(envs.TaskInstance):  # rf_gym counts the time limit: no need to here
    def __init__(self):
        from dm_control import suite
        self.env = suite.load("point_mass", "easy", task_kwargs={"time_limit": float("inf")})

    def reset(self, seed=None):
        self.env.task.random.seed(seed)
        return self.observe(self.env.reset())[:2]

    def step(self, action):  # observation, state, native, sparse (on target), fitness
        return envs.StepResult(*self.observe(self.env.step(action)), terminated=False)

    def observe(self, ts):
        o, dist, reward = ts.observation, self.env.physics.mass_to_target_dist(), ts.reward or 0.0
        state = {"position": o["position"], "velocity": o["velocity"], "distance": np.array(dist)}
        return np.concatenate([o["position"], o["velocity"]]), state, reward, dist < 0.02, reward


spec = envs.register_task(envs.TaskSpec(  # checks PointMass, reads its observation size
    name="point-mass-easy", description="Push a point mass onto the target at the centre.",
    factory=PointMass, action_dim=2, episode_length=1000, score_reduction="sum",
    score_range=(0.0, 1000.0), frames_per_candidate=8192, state_variables=envs.state_variables(
        ("position", (2,), "Mass position [x, y]; the target is at [0, 0].", "m"),
        ("velocity", (2,), "Mass velocity [x, y].", "m/s"),
        ("distance", (), "Distance from the mass to the target centre.", "m"))))
env, agent = gym.make(rf_gym.ENV_ID, task=spec, budget=3, workers=2), agents.make("greedy")
obs, info = env.reset(seed=0)
while info["budget_left"]:  # the best reward found: env.unwrapped.tree.best()
    obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
print(f"{spec.name} (observation_dim {spec.observation_dim}):\n{env.unwrapped.tree.render()}")

"""A third-party searcher in a few lines, using only the public API.

"Hill climber": start from two random inits, then always mutate the best node so far, and
cross it with the runner-up every third step. Run: python examples/custom_agent.py
"""

from __future__ import annotations

import gymnasium as gym

import agents
import rf_gym  # registers the env
import rf_gym.search.operators


class HillClimber(agents.Agent):
    """Mutates the best candidate; every third step crosses it with the runner-up."""

    name = "hill-climber"

    def plan(self, obs, info, slots):  # one action a step; agent.act(obs, info) is derived
        tree = info["tree"]
        elites = rf_gym.search.operators.elite_set(tree, 2)  # the two best ids (RF-Agent's rule)
        if len(tree) <= 2 or not elites:
            return [agents.make_action("init", rf_gym.ROOT, tree.capacity)]
        if len(elites) == 2 and len(tree) % 3 == 0:
            return [agents.make_action("crossover", elites[0], tree.capacity,
                                       partners=(elites[1],))]
        return [agents.make_action("mutation", elites[0], tree.capacity)]


agents.register("hill-climber", HillClimber, overwrite=True)

if __name__ == "__main__":
    env = gym.make("rf_gym/RewardDesign-v0", task="pendulum-swingup", budget=5,
                   frames_per_candidate=4096)
    agent = agents.make("hill-climber", seed=0)
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
        print(info["node"]["id"], info["node"]["operator"], f"{info['node']['scaled_score']:.3f}")
        done = terminated or truncated
    print(env.unwrapped.render() if env.unwrapped.render_mode else env.unwrapped.tree.best())

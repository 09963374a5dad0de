"""Steps per second of gymnasium's own SyncVectorEnv: what `dtpo-train bench-bridge` compares the
bridge with. Arguments: env id, number of environments, environment steps in all. The actions are
drawn before the clock starts (as the bridge's are), so only stepping is timed; finished episodes
are reset by the vector env's autoreset inside `step`."""

import json
import sys
import time

import gymnasium as gym

env_id, n, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync")
envs.action_space.seed(0)
rounds = max(1, steps // n)
actions = [envs.action_space.sample() for _ in range(min(rounds, 1000))]
envs.reset(seed=0)
start = time.perf_counter()
for k in range(rounds):
    envs.step(actions[k % len(actions)])
seconds = time.perf_counter() - start
print(json.dumps({"steps": rounds * n, "seconds": seconds, "steps_per_second": rounds * n / seconds}))

#!/usr/bin/env python3
"""Flies tree.json policies in the real gymnasium and compares each episode with `dtpo-train eval`.

For every TREE: make `gym.make(doc["env"])`, fly the tree's deterministic policy from
`env.reset(seed=i)`, i = 0..N-1, write each episode's start state (`env.unwrapped.state` right
after the reset) to a JSON file that `dtpo-train eval --initial-states` reads, run

    dtpo-train eval TREE --initial-states FILE --per-episode

and compare the returns episode by episode. Prints one JSON summary per tree (one line each).
The agreement is a measurement: the exit code is 0 whatever it is, unless --require-equal is given
(then 1 when any episode's return differs). 2 means something broke (a file, the binary).

Not part of the default tests: it needs gymnasium, which the Rust build does not. See
scripts/README.md for the pinned versions (gymnasium 1.4.0, NumPy 2.4.6, Python 3.11).

The interpreter here is written from docs/tree-format.md and dtpo-core's `fixed.rs`:
- every real of the file goes JSON decimal -> nearest f64 (Python's json) -> nearest f32;
- an `obs_encoding` of kind fixed with k fraction bits feeds the tree dequantize(quantize(x)):
  quantize(x) = x * 2^k exactly in f64, rounded to nearest with ties to even, saturated to the
  i32 range, NaN -> i32::MAX; dequantize(q) = q * 2^-k in f64, rounded to f32;
- a split sends x to `left` when x[feature] <= threshold in f32 (NaN goes right);
- the action is the leaf's `mean` (continuous) or `action.values[leaf.action]` (discrete); for a
  plant whose gymnasium action space is Discrete(n), that command is the index itself ([i]), and
  the index i is what gymnasium gets.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

import gymnasium as gym
import numpy as np

# Each plant's Rust state type (dtpo-core/src/env/*.rs), its fields in declaration order, which is
# also the order of gymnasium's `env.unwrapped.state`. The structs derive serde's Deserialize, so
# `dtpo-train eval --initial-states` reads each state as a JSON array in that order (or an object
# with these names). MountainCarContinuous-v0 uses MountainCar-v0's state type.
STATE_FIELDS = {
    "Pendulum-v1": ("PendulumState", ["theta", "theta_dot"]),
    "CartPole-v1": ("CartPoleState", ["x", "x_dot", "theta", "theta_dot"]),
    "Acrobot-v1": ("AcrobotState", ["theta1", "theta2", "theta1_dot", "theta2_dot"]),
    "MountainCar-v0": ("MountainCarState", ["position", "velocity"]),
    "MountainCarContinuous-v0": ("MountainCarState", ["position", "velocity"]),
}

I32_MIN, I32_MAX = -(2**31), 2**31 - 1


class TreeError(Exception):
    pass


def f32(x):
    """The nearest f32 of a JSON number (read by Python's json as the nearest f64)."""
    v = np.float32(float(x))
    if not np.isfinite(v):
        raise TreeError(f"{x!r} is not a finite f32")
    return v


class Tree:
    """A format-1 tree.json, enough of it to fly the deterministic policy exactly."""

    def __init__(self, doc):
        if doc.get("format") != "dtpo-tree" or doc.get("version") != 1:
            raise TreeError("not a dtpo-tree format 1 file")
        self.env = doc["env"]
        self.features = list(doc["features"])
        action = doc["action"]
        self.kind = action["kind"]
        if self.kind == "continuous":
            self.low = [f32(v) for v in action["low"]]
            self.high = [f32(v) for v in action["high"]]
        elif self.kind == "discrete":
            self.values = [[f32(v) for v in command] for command in action["values"]]
        else:
            raise TreeError(f"unknown action kind {self.kind!r}")
        enc = doc["obs_encoding"]
        if enc["kind"] == "f32":
            self.frac_bits = None
        elif enc["kind"] == "fixed":
            self.frac_bits = int(enc["frac_bits"])
            if not 0 <= self.frac_bits <= 31:
                raise TreeError(f"frac_bits {self.frac_bits} is outside 0..=31")
        else:
            raise TreeError(f"unknown obs_encoding kind {enc['kind']!r}")
        # Nodes keep the file's numbering: children are indexes into this list.
        self.nodes = []
        for i, n in enumerate(doc["nodes"]):
            if "feature" in n:
                self.nodes.append(("split", int(n["feature"]), f32(n["threshold"]), int(n["left"]), int(n["right"])))
            elif "mean" in n and self.kind == "continuous":
                self.nodes.append(("leaf", [f32(v) for v in n["mean"]]))
            elif "action" in n and self.kind == "discrete":
                self.nodes.append(("leaf", self.values[int(n["action"])]))
            else:
                raise TreeError(f"node {i}: not a split or a {self.kind} leaf")

    def quantize(self, x):
        """dtpo_core::fixed::FixedPoint::quantize: x·2^k exact in f64, ties to even, saturated."""
        if np.isnan(x):
            return I32_MAX
        s = float(x) * float(1 << self.frac_bits)  # exact: an f32 times a power of two <= 2^31
        if s >= float(I32_MAX):
            return I32_MAX
        if s <= float(I32_MIN):
            return I32_MIN
        return int(np.rint(s))  # round half to even

    def dequantize(self, q):
        """dtpo_core::fixed::FixedPoint::dequantize: q·2^-k in f64, rounded to f32."""
        return np.float32(float(q) / float(1 << self.frac_bits))

    def tree_input(self, obs):
        """What the tree sees: the f32 observation, or its fixed-point round trip."""
        x = [np.float32(v) for v in obs]
        if self.frac_bits is not None:
            x = [self.dequantize(self.quantize(v)) for v in x]
        return x

    def command(self, obs):
        """The deterministic command (a list of f32) for an f32 observation."""
        x = self.tree_input(obs)
        i = 0
        for _ in range(len(self.nodes) + 1):
            node = self.nodes[i]
            if node[0] == "leaf":
                return node[1]
            _, feature, threshold, left, right = node
            i = left if x[feature] <= threshold else right  # f32 comparison; NaN is False
        raise TreeError("the tree has a cycle")


def gym_action(tree, env, command):
    """The command as gymnasium's action space takes it."""
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        # dtpo's discrete plants take action i as the command [i as f32].
        if len(command) != 1 or not float(command[0]).is_integer() or not 0 <= int(command[0]) < space.n:
            raise TreeError(f"command {command} is not an action index of {tree.env}")
        return int(command[0])
    return np.array(command, dtype=np.float32)


def start_state(env_id, env):
    """env.unwrapped.state right after the reset, as the JSON array dtpo-train reads."""
    state = [float(v) for v in np.asarray(env.unwrapped.state).tolist()]
    if len(state) != len(STATE_FIELDS[env_id][1]):
        raise TreeError(f"{env_id}: gymnasium's state has {len(state)} values, expected {STATE_FIELDS[env_id][1]}")
    return state


def fly(tree, episodes, trace_episodes=()):
    """Returns per episode, start states, and the per-step records of trace_episodes."""
    env = gym.make(tree.env)
    returns, starts, traces = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=i)
        starts.append(start_state(tree.env, env))
        steps = [] if i in trace_episodes else None
        ret, done = 0.0, False
        while not done:
            obs = np.asarray(obs, dtype=np.float32)
            command = tree.command(obs)
            action = gym_action(tree, env, command)
            if steps is not None:
                steps.append({"obs": [float(v) for v in obs], "action": [float(v) for v in command],
                              "state": [float(v) for v in np.asarray(env.unwrapped.state).tolist()]})
            obs, reward, terminated, truncated, _ = env.step(action)
            ret += float(reward)
            done = terminated or truncated
        returns.append(ret)
        if steps is not None:
            traces.append({"episode": i, "return": ret, "steps": steps,
                           "final_obs": [float(v) for v in np.asarray(obs, np.float32)]})
    env.close()
    return returns, starts, traces


def dtpo_eval(binary, tree_path, states_path):
    cmd = [binary, "eval", tree_path, "--initial-states", states_path, "--per-episode"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {run.returncode}: {run.stderr.strip()}")
    return json.loads(run.stdout)["returns"]


def compare(tree_path, tree, gym_returns, dtpo_returns):
    n = len(gym_returns)
    if len(dtpo_returns) != n:
        raise RuntimeError(f"dtpo-train eval gave {len(dtpo_returns)} returns for {n} start states")
    diffs = [abs(g - d) for g, d in zip(gym_returns, dtpo_returns)]
    differing = [i for i, (g, d) in enumerate(zip(gym_returns, dtpo_returns)) if g != d]
    first = None
    if differing:
        i = differing[0]
        first = {"episode": i, "reset_seed": i, "gymnasium_return": gym_returns[i], "dtpo_return": dtpo_returns[i]}
    return {
        "tree": tree_path,
        "env": tree.env,
        "action": tree.kind,
        "obs_encoding": "f32" if tree.frac_bits is None else f"fixed:{tree.frac_bits}",
        "episodes": n,
        "gymnasium_mean_return": math.fsum(gym_returns) / n,
        "dtpo_mean_return": math.fsum(dtpo_returns) / n,
        "identical_returns": n - len(differing),
        "max_abs_return_difference": max(diffs),
        "differing_episodes": differing,
        "first_difference": first,
    }


def evaluate(path, args, states_dir, stems):
    """One tree: fly it in gymnasium, run dtpo-train eval on the same start states, compare."""
    with open(path, encoding="utf-8") as f:
        tree = Tree(json.load(f))
    if tree.env not in STATE_FIELDS:
        raise TreeError(f"env {tree.env!r} is not one of {sorted(STATE_FIELDS)}")
    gym_returns, starts, _ = fly(tree, args.episodes)
    stem = os.path.basename(os.path.dirname(os.path.abspath(path))) + "-" + os.path.basename(path)
    stem = stem.removesuffix(".json")
    while stem in stems:
        stem += "+"
    stems.add(stem)
    states_path = os.path.join(states_dir, stem + ".states.json")
    with open(states_path, "w", encoding="utf-8") as f:
        json.dump(starts, f)  # floats as Python's shortest round-trip repr
        f.write("\n")
    dtpo_returns = dtpo_eval(args.dtpo_train, path, states_path)
    summary = compare(path, tree, gym_returns, dtpo_returns)
    if args.states_dir:
        summary["initial_states"] = states_path
    if args.per_episode:
        summary["gymnasium_returns"] = gym_returns
        summary["dtpo_returns"] = dtpo_returns
    traced = list(range(args.episodes)) if args.trace_all else summary["differing_episodes"]
    if args.trace and traced:
        os.makedirs(args.trace, exist_ok=True)
        _, _, traces = fly(tree, traced[-1] + 1, trace_episodes=set(traced))
        trace_path = os.path.join(args.trace, stem + ".trace.json")
        with open(trace_path, "w", encoding="utf-8") as f:
            json.dump({"tree": path, "env": tree.env, "episodes": traces}, f)
        summary["trace"] = trace_path
    return summary


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("trees", nargs="+", metavar="TREE", help="tree.json files")
    ap.add_argument("--episodes", "-n", type=int, default=100, help="episodes, reset seeds 0..N-1 (default 100)")
    ap.add_argument("--dtpo-train", default="target/release/dtpo-train", help="the dtpo-train binary")
    ap.add_argument("--states-dir", help="keep each tree's start states here (TREE_STEM.states.json); "
                    "default: a temporary directory")
    ap.add_argument("--per-episode", action="store_true", help="also print both return lists")
    ap.add_argument("--trace", metavar="DIR", help="write DIR/TREE_STEM.trace.json: gymnasium's observations, "
                    "commands and states (before each step), step by step, of every episode whose return "
                    "differs, to find where the two part")
    ap.add_argument("--trace-all", action="store_true", help="with --trace: every episode, not only those whose "
                    "returns differ (equal returns can hide states that part)")
    ap.add_argument("--require-equal", action="store_true", help="exit 1 if any episode's return differs")
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    if not os.path.exists(args.dtpo_train):
        ap.error(f"{args.dtpo_train} does not exist: cargo build --release -p dtpo-train, or pass --dtpo-train")

    all_equal, stems = True, set()
    with tempfile.TemporaryDirectory(prefix="gym_eval.") as tmp:
        states_dir = args.states_dir or tmp
        os.makedirs(states_dir, exist_ok=True)
        for path in args.trees:
            try:
                summary = evaluate(path, args, states_dir, stems)
            except Exception as e:  # noqa: BLE001 - any failure is exit 2, with the tree named
                print(f"gym_eval: {path}: {type(e).__name__}: {e}", file=sys.stderr)
                sys.exit(2)
            all_equal &= summary["identical_returns"] == summary["episodes"]
            print(json.dumps(summary), flush=True)
    sys.exit(1 if args.require_equal and not all_equal else 0)


if __name__ == "__main__":
    main()

"""dtpo-train's gymnasium bridge: steps gymnasium environments for the Rust trainer over a pipe.

The trainer starts this program (`python3 -c <this file>` with `$DTPO_PYTHON` or `python3`;
the text is compiled into the binary, so an installed dtpo-train needs no checkout) and talks to
it over stdin/stdout in frames of

    request:  u32 length (of what follows), u8 op, payload
    reply:    u32 length, u8 status (0 ok, 1 error), payload (an error: one UTF-8 line)

all little-endian. The ops (dtpo-train/src/sim/gym.rs is the other side):

    SPEC   id (UTF-8)                       -> JSON: spaces, episode length, threshold, version
    RESET  n, n x (u32 lane, u64 seed)      -> n x obs f32
    STEP   n, n x u32 lane, n x act f32     -> n x obs f32, n x reward f64, n x u8 flags
                                               (bit 0 terminated, bit 1 truncated)
    REPLAY n, n x (u32 lane, u64 seed, u32 count), sum(count) x act f32
                                            -> n x obs f32: reset(seed) then the actions
    CLOSE                                   -> (exits)

A lane is one environment made with `gymnasium.make(id)` (created when its index is first
named). One STEP message steps every lane it names, in a loop, as gymnasium's SyncVectorEnv
does, but without its autoreset: the trainer decides when an episode starts and with which seed,
so a run is a pure function of its seed and a state is (seed, actions since the reset).
"""

import json
import os
import struct
import sys

SPEC, RESET, STEP, REPLAY, CLOSE = 1, 2, 3, 4, 5


def main():
    # The protocol owns the original stdout; anything an environment prints goes to stderr.
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    inp = sys.stdin.buffer

    def reply(status, payload):
        out.write(struct.pack("<IB", len(payload) + 1, status) + payload)
        out.flush()

    def fail(message):
        reply(1, " ".join(str(message).split()).encode("utf-8", "replace"))

    def read_exact(n):
        buf = inp.read(n)
        if buf is None or len(buf) < n:
            sys.exit(0)  # the trainer closed the pipe: nothing left to do
        return buf

    try:
        import gymnasium as gym
        import numpy as np
    except ImportError as e:
        # Answer the first request with the reason, so the trainer can say it in one line.
        head = read_exact(5)
        read_exact(struct.unpack("<I", head[:4])[0] - 1)
        fail(f"{e.name or e} is not installed for {sys.executable} (pip install gymnasium)")
        return

    env_id = None
    envs = []
    obs_dim = act_dim = 0
    discrete = False

    def lane(i):
        while len(envs) <= i:
            envs.append(gym.make(env_id))
        return envs[i]

    def obs_bytes(rows):
        return np.asarray(rows, dtype="<f4").reshape(len(rows), obs_dim).tobytes()

    def act(row):
        return int(row[0]) if discrete else row

    def bounds(values):
        # JSON has no infinities: a missing bound is sent as null.
        return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=np.float64).ravel()]

    def describe(space):
        return f"{type(space).__name__} {space}"

    while True:
        head = read_exact(5)
        length, op = struct.unpack("<IB", head)
        body = read_exact(length - 1)
        try:
            if op == SPEC:
                env_id = body.decode("utf-8")
                try:
                    env = gym.make(env_id)
                except Exception as e:  # unknown id, missing extra (box2d, mujoco), bad kwargs
                    fail(f"gymnasium cannot make {env_id!r}: {type(e).__name__}: {e}")
                    continue
                o, a = env.observation_space, env.action_space
                if not isinstance(o, gym.spaces.Box) or len(o.shape) != 1:
                    fail(f"{env_id}: observation space {describe(o)} is not supported "
                         "(a one-dimensional Box is)")
                    continue
                if isinstance(a, gym.spaces.Discrete):
                    if a.start != 0:
                        fail(f"{env_id}: action space {describe(a)} starts at {a.start}, not 0")
                        continue
                    action = {"discrete": int(a.n)}
                    discrete, act_dim = True, 1
                elif isinstance(a, gym.spaces.Box) and len(a.shape) == 1:
                    action = {"low": bounds(a.low), "high": bounds(a.high)}
                    act_dim = int(a.shape[0])
                else:
                    fail(f"{env_id}: action space {describe(a)} is not supported "
                         "(a one-dimensional Box or a Discrete is)")
                    continue
                obs_dim = int(o.shape[0])
                envs.append(env)
                spec = {
                    "obs_low": bounds(o.low),
                    "obs_high": bounds(o.high),
                    "action": action,
                    "max_episode_steps": env.spec.max_episode_steps,
                    "reward_threshold": env.spec.reward_threshold,
                    "gymnasium": gym.__version__,
                    "python": sys.version.split()[0],
                }
                reply(0, json.dumps(spec).encode())
            elif op == RESET:
                (n,) = struct.unpack_from("<I", body)
                pairs = struct.unpack_from(f"<{'IQ' * n}", body, 4)
                rows = [lane(pairs[2 * k]).reset(seed=pairs[2 * k + 1])[0] for k in range(n)]
                reply(0, obs_bytes(rows))
            elif op == STEP:
                (n,) = struct.unpack_from("<I", body)
                lanes = struct.unpack_from(f"<{n}I", body, 4)
                actions = np.frombuffer(body, dtype="<f4", count=n * act_dim, offset=4 + 4 * n)
                # Python ints for a Discrete space, rows for a Box: what env.step takes fastest.
                actions = actions.astype(np.int64).tolist() if discrete else actions.reshape(n, act_dim)
                if n and max(lanes) >= len(envs):
                    lane(max(lanes))
                rows, rewards, flags = [], [], bytearray(n)
                for k, i in enumerate(lanes):
                    o, r, te, tr, _ = envs[i].step(actions[k])
                    rows.append(o)
                    rewards.append(r)
                    if te or tr:
                        flags[k] = (1 if te else 0) | (2 if tr else 0)
                obs = np.concatenate(rows).astype("<f4", copy=False) if n else np.empty(0, "<f4")
                reply(0, obs.tobytes() + struct.pack(f"<{n}d", *rewards) + bytes(flags))
            elif op == REPLAY:
                (n,) = struct.unpack_from("<I", body)
                heads = struct.unpack_from(f"<{'IQI' * n}", body, 4)
                total = sum(heads[3 * k + 2] for k in range(n))
                actions = np.frombuffer(body, dtype="<f4", count=total * act_dim, offset=4 + 16 * n)
                actions = actions.reshape(total, act_dim)
                rows, at = [], 0
                for k in range(n):
                    i, seed, count = heads[3 * k : 3 * k + 3]
                    env = lane(i)
                    o = env.reset(seed=seed)[0]
                    for j in range(count):
                        o, _, te, tr, _ = env.step(act(actions[at + j]))
                        if (te or tr) and j + 1 < count:
                            raise ValueError(f"lane {i}: the episode of seed {seed} ended after "
                                             f"{j + 1} of {count} replayed actions")
                    at += count
                    rows.append(o)
                reply(0, obs_bytes(rows))
            elif op == CLOSE:
                reply(0, b"")
                return
            else:
                fail(f"unknown request {op}")
        except Exception as e:
            fail(f"{type(e).__name__}: {e}")


if __name__ == "__main__":
    main()

"""Issue 17's replay memory: whole frame stacks (obs + next_obs per transition) against frames shared between
the stacks (``ReplayStorage(frame_stack=k)``), at 84x84 RGB stacked 3.

    python scripts/bench/pixel_replay_memory.py [size=84] [frame_stack=3] [fill=2000] [episode=200]
        [batch=256] [repeats=50] [capacity=100000]

Both layouts are filled with ``fill`` transitions (1 env, episodes of ``episode`` steps, the ring
wrapped once: twice ``fill`` rows written) of random frames stacked as PixelObservation stacks them,
then for each:

1. bytes per transition: the storage's ``nbytes`` over ``fill`` (with the shared layout's final-frame
   ring as the episodes grew it), and that times ``capacity`` (the old layout is not allocated at
   ``capacity``: 12.7 GB);
2. sampling: the median seconds (over ``repeats``) of one uniform batch of ``batch`` transitions, the
   stacks alone (``obs_at`` + ``next_obs_at``) and the whole float32 CPU batch (``to_batch``);
3. writing: the median seconds per ``add`` (the shared layout checks each row's stacks).

Under a minute on a laptop core. Results go to bench/results/pixel_replay_memory-*.json.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import script_args, write_result  # noqa: E402


def fill(storage, rows: int, k: int, frame: tuple, episode: int, rng) -> list[float]:
    """Random frames through a stacking like PixelObservation's (a reset repeats the first frame);
    returns the seconds of each add."""
    def new_frame():
        return rng.integers(0, 256, frame, dtype=np.uint8)

    stack, t, times = [new_frame()] * k, 0, []
    for _ in range(rows):
        nxt = stack[1:] + [new_frame()]
        t += 1
        done = t % episode == 0
        row = {"obs": np.concatenate(stack)[None], "next_obs": np.concatenate(nxt)[None],
               "action": rng.uniform(-1, 1, (1, 6)), "reward": rng.normal(size=1), "terminated": np.zeros(1)}
        start = time.perf_counter()
        storage.add(row, np.array([done]))
        times.append(time.perf_counter() - start)
        stack = [new_frame()] * k if done else nxt
    return times


def median_seconds(fn, repeats: int) -> float:
    fn()  # warm
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: list[str]) -> None:
    import torch

    from lfd.data.storage import ReplayStorage, to_batch

    args = script_args(argv)
    size, k = int(args.get("size", 84)), int(args.get("frame_stack", 3))
    n, episode, batch = int(args.get("fill", 2000)), int(args.get("episode", 200)), int(args.get("batch", 256))
    repeats, capacity = int(args.get("repeats", 50)), int(args.get("capacity", 100_000))
    torch.set_num_threads(1)
    frame = (3, size, size)
    shape = (3 * k, size, size)
    result: dict = {"size": size, "frame_stack": k, "frame_bytes": int(np.prod(frame)), "fill": n, "episode": episode,
                    "batch": batch, "repeats": repeats, "capacity": capacity}
    for name, stack in (("whole_stacks", 0), ("shared_frames", k)):
        storage = ReplayStorage(n, 1, shape, 6, obs_dtype=np.uint8, frame_stack=stack)
        adds = fill(storage, 2 * n, k, frame, episode, np.random.default_rng(0))
        rng = np.random.default_rng(1)
        draw = lambda: storage.sample_rows(rng, batch)  # noqa: E731

        def stacks():
            rows, envs = draw()
            storage.obs_at(rows, envs), storage.next_obs_at(rows, envs)

        def whole_batch():
            rows, envs = draw()
            to_batch(storage, rows, envs, None, None, torch.device("cpu"))

        per = storage.nbytes / n
        result[name] = {"bytes_per_transition": round(per, 1), "frames_per_transition": round(per / np.prod(frame), 3),
                        "gb_at_capacity": round(per * capacity / 1e9, 2),
                        "stacks_s": median_seconds(stacks, repeats), "to_batch_s": median_seconds(whole_batch, repeats),
                        "add_s": statistics.median(adds)}
        r = result[name]
        print(f"{name}: {r['bytes_per_transition']:.0f} bytes/transition ({r['frames_per_transition']:.3f} frames), "
              f"{r['gb_at_capacity']:.2f} GB per {capacity} transitions; batch of {batch}: stacks "
              f"{1e3 * r['stacks_s']:.2f} ms, to_batch {1e3 * r['to_batch_s']:.2f} ms; add {1e6 * r['add_s']:.0f} us",
              flush=True)
        del storage
    old, new = result["whole_stacks"], result["shared_frames"]
    result["memory_ratio"] = round(old["bytes_per_transition"] / new["bytes_per_transition"], 2)
    result["to_batch_ratio"] = round(new["to_batch_s"] / old["to_batch_s"], 3)
    print(f"memory: whole / shared = {result['memory_ratio']}x; to_batch time shared / whole = {result['to_batch_ratio']}")
    write_result("pixel_replay_memory", result)


if __name__ == "__main__":
    main(sys.argv[1:])

"""DrQ's random shift (algo.augment=shift, lfd.models.cnn.random_shift) against the per-pixel gather it
replaced, on one CPU thread: the same output for the same seed, and the median milliseconds of each.

    python scripts/bench/shift_speed.py [shapes=128x9x48x48,256x9x84x84] [repeats=15]

Each shape is a float32 batch (B x C x H x W) as the pixel update sees it (frames stacked on C). The
baseline is the gather the encoder used until 86d75ab: one index per output pixel into the padded
batch. Results go to bench/results/shift_speed-*.json.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import script_args, write_result  # noqa: E402

from lfd.models.cnn import random_shift  # noqa: E402


def gather_shift(obs: torch.Tensor, pad: int = 4) -> torch.Tensor:
    """The baseline: pad (replicate), then one gathered index per output pixel (same draws as random_shift)."""
    n, c, h, w = obs.shape
    padded = torch.nn.functional.pad(obs, (pad, pad, pad, pad), mode="replicate")
    dy = torch.randint(0, 2 * pad + 1, (n, 1), device=obs.device)
    dx = torch.randint(0, 2 * pad + 1, (n, 1), device=obs.device)
    rows = (torch.arange(h, device=obs.device)[None] + dy)[:, None, :, None]
    cols = (torch.arange(w, device=obs.device)[None] + dx)[:, None, None, :]
    batch = torch.arange(n, device=obs.device)[:, None, None, None]
    channel = torch.arange(c, device=obs.device)[None, :, None, None]
    return padded[batch, channel, rows, cols]


def median_ms(fn, x: torch.Tensor, repeats: int) -> float:
    fn(x)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn(x)
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def main() -> None:
    args = script_args()
    torch.set_num_threads(1)
    repeats = int(args.get("repeats", 15))
    rows = {}
    for shape in args.get("shapes", "128x9x48x48,256x9x84x84").split(","):
        dims = tuple(int(d) for d in shape.split("x"))
        x = torch.rand(dims) * 255
        torch.manual_seed(0)
        baseline = gather_shift(x)
        torch.manual_seed(0)
        same = torch.equal(baseline, random_shift(x))
        old, new = median_ms(gather_shift, x, repeats), median_ms(random_shift, x, repeats)
        rows[shape] = {"same_output": same, "gather_ms": round(old, 2), "slice_ms": round(new, 2),
                       "speedup": round(old / new, 2)}
        print(f"{shape}: same output {same}; gather {old:.1f} ms, slices {new:.1f} ms: {old / new:.2f}x", flush=True)
    write_result("shift_speed", {"repeats": repeats, "threads": 1, "shapes": rows})


if __name__ == "__main__":
    main()

"""model=cnn's encoder on a channels-last input (lfd.models.cnn.PixelEncoder.conv_features) against the
plain NCHW input it used before, on one CPU thread: the same features, and the median milliseconds of a
forward pass without a graph and of a forward and backward pass, each pair timed in turn (A B A B ...).

    python scripts/bench/encoder_speed.py [sizes=48x2x16,84x4x32] [batch=128] [frames=3] [repeats=15]

Each size is ``frame size x conv_layers x conv_channels`` (48x2x16: the CPU-sized pixel benchmarks;
84x4x32: DrQ's), on a batch of ``frames`` stacked RGB frames. Results go to bench/results/encoder_speed-*.json.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import script_args, write_result  # noqa: E402

from lfd.models.cnn import PixelEncoder  # noqa: E402


def nchw_features(encoder: PixelEncoder, obs: torch.Tensor) -> torch.Tensor:
    """The baseline: the convolutions on the contiguous (N, C, H, W) input, as before."""
    return encoder.convs(obs / 255.0).flatten(1)


def paired_ms(old, new, repeats: int) -> tuple[float, float]:
    """Median ms of ``old()`` and of ``new()``, timed alternately after one warm-up call each."""
    old(), new()
    times: dict[str, list[float]] = {"old": [], "new": []}
    for _ in range(repeats):
        for name, fn in (("old", old), ("new", new)):
            start = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - start) * 1e3)
    return statistics.median(times["old"]), statistics.median(times["new"])


def main() -> None:
    args = script_args()
    torch.set_num_threads(1)
    repeats, batch, frames = int(args.get("repeats", 15)), int(args.get("batch", 128)), int(args.get("frames", 3))
    rows = {}
    for size in args.get("sizes", "48x2x16,84x4x32").split(","):
        pixels, layers, channels = (int(d) for d in size.split("x"))
        torch.manual_seed(0)
        encoder = PixelEncoder((3 * frames, pixels, pixels), layers, channels)
        obs = torch.randint(0, 256, (batch, 3 * frames, pixels, pixels)).float()
        with torch.no_grad():
            same = torch.allclose(nchw_features(encoder, obs), encoder.conv_features(obs), atol=1e-5)

        def backward(features):
            return lambda: features(obs).sum().backward()

        with torch.no_grad():
            fwd_old, fwd_new = paired_ms(lambda: nchw_features(encoder, obs), lambda: encoder.conv_features(obs),
                                         repeats)
        bwd_old, bwd_new = paired_ms(backward(lambda x: nchw_features(encoder, x)), backward(encoder.conv_features),
                                     repeats)
        rows[size] = {"same_features": same, "forward_nchw_ms": round(fwd_old, 2),
                      "forward_channels_last_ms": round(fwd_new, 2), "forward_speedup": round(fwd_old / fwd_new, 2),
                      "forward_backward_nchw_ms": round(bwd_old, 2),
                      "forward_backward_channels_last_ms": round(bwd_new, 2),
                      "forward_backward_speedup": round(bwd_old / bwd_new, 2)}
        print(f"{size} (batch {batch}): same features {same}; forward {fwd_old:.1f} -> {fwd_new:.1f} ms "
              f"({fwd_old / fwd_new:.2f}x), forward+backward {bwd_old:.1f} -> {bwd_new:.1f} ms "
              f"({bwd_old / bwd_new:.2f}x)", flush=True)
    write_result("encoder_speed", {"repeats": repeats, "threads": 1, "batch": batch, "frames": frames,
                                   "sizes": rows})


if __name__ == "__main__":
    main()

"""The frame embedding phi behind reward=video, learned by temporal distance classification (TDC).

Aytar, Pfaff, Budden, Paine, Wang, de Freitas (2018), "Playing hard exploration games by watching
YouTube": a small CNN phi maps a frame to an embedding; a classifier tau reads the elementwise
product phi(v) * phi(w) of two frames of the same video and predicts which bin their temporal
distance |i - j| falls into (the paper's bins: [0], [1], [2], [3-4], [5-20], [21-200]). Frames close
in time then embed close together, so the cosine between an agent's frame and a demo frame says
how far along the demo the agent is. lfd trains phi itself, on the demo video alone, before RL
starts (no downloaded weights), and optionally refreshes it during RL on the demo video and the
agent's own recent episodes (``reward.embedding.refresh_every``); everything is drawn from the run's seed.

phi's output is unit length (so tau's input is a cosine split over dimensions, and the checkpoint
reward's cos(phi(o), phi(c)) is a plain dot product).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from lfd.errors import LfdError


class FrameEmbedding(nn.Module):
    """uint8-valued frames (B, C, H, W) -> unit embeddings (B, dim): the demo video's mean frame
    subtracted (a demo's frames share most pixels: what moves is what tells them apart), three
    stride-2 3x3 convolutions (ReLU), flattened (where things are matters), a linear layer."""

    def __init__(self, frame_shape: tuple, dim: int = 32, width: int = 16):
        super().__init__()
        c, h, w = (int(x) for x in frame_shape)
        self.convs = nn.Sequential(nn.Conv2d(c, width, 3, stride=2, padding=1), nn.ReLU(),
                                   nn.Conv2d(width, width, 3, stride=2, padding=1), nn.ReLU(),
                                   nn.Conv2d(width, width, 3, stride=2, padding=1), nn.ReLU())
        out = lambda n: (((n + 1) // 2 + 1) // 2 + 1) // 2  # noqa: E731 (three stride-2, padding-1 convolutions)
        self.head = nn.Linear(width * out(h) * out(w), dim)
        self.register_buffer("mean_frame", torch.zeros(c, h, w))

    def set_mean_frame(self, video: torch.Tensor) -> None:
        self.mean_frame.copy_(video.float().mean(dim=0))

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        x = self.convs((frames.float() - self.mean_frame) / 255.0).flatten(1)
        return F.normalize(self.head(x), dim=-1)


class TDCClassifier(nn.Module):
    """tau: phi(v) * phi(w) -> logits over the distance bins. The product of unit vectors is small:
    the first layer's scale learns the size."""

    def __init__(self, dim: int, bins: int, hidden: int = 64):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(dim, hidden), nn.ReLU(), nn.Linear(hidden, bins))

    def forward(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return self.net(a * b * a.shape[-1])


def check_bins(edges) -> list[int]:
    """The bins' lower edges, e.g. [0, 1, 2, 3, 5, 21, 201]: bin k is [edges[k], edges[k + 1] - 1]."""
    edges = [int(e) for e in edges]
    if len(edges) < 3 or edges[0] != 0 or any(b <= a for a, b in zip(edges, edges[1:])):
        raise LfdError(f"reward.embedding.bins must be increasing lower edges starting at 0 with at least two bins "
                       f"(e.g. [0, 1, 2, 3, 5, 21, 201]), got {edges}")
    return edges


def sample_pairs(length: int, edges: list[int], n: int, generator: torch.Generator) -> tuple:
    """``n`` frame pairs (i, j) of a ``length``-frame video and their bin: a bin uniformly among those
    the video is long enough for, a distance uniformly in it, then a start uniformly."""
    usable = [k for k in range(len(edges) - 1) if edges[k] <= length - 1]
    lows = torch.tensor([edges[k] for k in usable])
    highs = torch.tensor([min(edges[k + 1] - 1, length - 1) for k in usable])
    pick = torch.randint(0, len(usable), (n,), generator=generator)
    u = torch.rand(n, generator=generator)
    dist = lows[pick] + (u * (highs[pick] - lows[pick] + 1).float()).long().clamp(max=highs[pick] - lows[pick])
    start = (torch.rand(n, generator=generator) * (length - dist).float()).long()
    first, second = start, start + dist
    swap = torch.rand(n, generator=generator) < 0.5  # the distance, not its sign: either order
    i, j = torch.where(swap, second, first), torch.where(swap, first, second)
    return i, j, torch.tensor(usable)[pick]


def train_tdc(phi: FrameEmbedding, tau: TDCClassifier, videos, edges: list[int], steps: int, lr: float,
              batch_size: int, generator: torch.Generator, weights=None) -> list[float]:
    """``steps`` Adam steps of TDC; each step's pairs come from one of ``videos`` ((T, C, H, W) uint8 on
    phi's device, or a list of them: drawn with probabilities ``weights``). The loss of each step."""
    videos = [videos] if isinstance(videos, torch.Tensor) else list(videos)
    probs = torch.tensor(weights if weights is not None else [1.0] * len(videos), dtype=torch.float64)
    params = list(phi.parameters()) + list(tau.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    losses = []
    for _ in range(steps):
        video = videos[int(torch.multinomial(probs, 1, generator=generator))] if len(videos) > 1 else videos[0]
        i, j, label = sample_pairs(video.shape[0], edges, batch_size, generator)
        device = video.device
        logits = tau(phi(video[i.to(device)]), phi(video[j.to(device)]))
        loss = F.cross_entropy(logits, label.to(device))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses


def embed(phi: FrameEmbedding, frames: torch.Tensor, chunk: int = 256) -> torch.Tensor:
    """phi of many frames (T, C, H, W), without gradients, in chunks."""
    with torch.no_grad():
        return torch.cat([phi(frames[k:k + chunk]) for k in range(0, frames.shape[0], chunk)])


def to_channels_first(frames: np.ndarray, grayscale: bool = False) -> np.ndarray:
    """(T, H, W, 3) uint8 -> (T, C, H, W), RGB or BT.601 luma (as env.pixels.grayscale renders it)."""
    if grayscale:
        from lfd.envs.pixels import _LUMA

        return (frames.astype(np.float32) @ _LUMA).round().clip(0, 255).astype(np.uint8)[:, None]
    return np.ascontiguousarray(frames.transpose(0, 3, 1, 2))

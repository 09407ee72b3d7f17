"""The conv encoder for pixel observations (model=cnn, env.obs=pixels).

SAC-AE's and DrQ's encoder (Yarats et al. 2019, "Improving Sample Efficiency in Model-Free RL from
Images"; Kostrikov, Yarats, Fergus 2020, "Image Augmentation Is All You Need"): pixels / 255, then
``conv_layers`` 3x3 convolutions of ``conv_channels`` each (the first with stride 2, the others
stride 1, ReLU after each), flattened, a Linear layer to ``encoder_features``, LayerNorm and tanh
(the head, :func:`feature_head`). At 84x84 the convolutions leave 32 x 35 x 35; at 32x32, 32 x 9 x 9.
"""

from __future__ import annotations

import torch
from torch import nn

from lfd.errors import LfdError


def conv_output_size(size: int, layers: int) -> int:
    """Height (or width) after a stride-2 3x3 convolution and ``layers - 1`` stride-1 ones (no padding)."""
    return (size - 3) // 2 + 1 - 2 * (layers - 1)


def feature_head(conv_width: int, features: int) -> nn.Module:
    """Linear -> LayerNorm -> tanh: the encoder's head, and the DrQ actor's own trunk on the same convolutions."""
    return nn.Sequential(nn.Linear(conv_width, features), nn.LayerNorm(features), nn.Tanh())


class PixelEncoder(nn.Module):
    """uint8-valued frames (B, C, H, W) as floats -> features (B, encoder_features) in [-1, 1]."""

    def __init__(self, obs_shape: tuple, layers: int = 4, channels: int = 32, features: int = 50):
        super().__init__()
        if len(obs_shape) != 3:
            raise LfdError(f"model=cnn reads images (C, H, W); this env's observation has shape {tuple(obs_shape)}")
        c, h, w = (int(x) for x in obs_shape)
        oh, ow = conv_output_size(h, layers), conv_output_size(w, layers)
        if oh < 1 or ow < 1:
            smallest = 2 * (2 * (layers - 1) + 1) + 1
            raise LfdError(f"model=cnn: {w}x{h} frames are too small for {layers} 3x3 convolutions (stride 2, then 1): "
                           f"env.pixels.width and height must be >= {smallest}")
        convs: list[nn.Module] = [nn.Conv2d(c, channels, 3, stride=2), nn.ReLU()]
        for _ in range(layers - 1):
            convs += [nn.Conv2d(channels, channels, 3, stride=1), nn.ReLU()]
        self.convs = nn.Sequential(*convs)
        self.conv_width, self.features = channels * oh * ow, features
        self.head = feature_head(self.conv_width, features)

    def conv_features(self, obs: torch.Tensor) -> torch.Tensor:
        """The convolutions' output, flattened (B, conv_width): what the head (or an actor's trunk) reads."""
        # A channels-last input takes oneDNN's fast path on a CPU (this 2-core box, a 2-layer encoder's
        # forward and backward on 128 frames of 9 x 48 x 48: about 55 -> 37 ms, median of 4, under load);
        # the weights stay contiguous (TRPO flattens them), and flatten keeps the (C, H, W) order.
        return self.convs((obs / 255.0).contiguous(memory_format=torch.channels_last)).flatten(1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.conv_features(obs))


AUGMENTATIONS = ("none", "shift")  # algo.augment


def random_shift(obs: torch.Tensor, pad: int = 4) -> torch.Tensor:
    """DrQ's image augmentation (Kostrikov, Yarats, Fergus 2020): pad each frame by ``pad`` pixels,
    repeating the border (replicate), and crop it back to (H, W) at a random integer offset in
    [0, 2 pad] per sample (the same offset for every channel, so a stack shifts as one). (B, C, H, W)."""
    n, _, h, w = obs.shape
    padded = torch.nn.functional.pad(obs, (pad, pad, pad, pad), mode="replicate")
    dy = torch.randint(0, 2 * pad + 1, (n,), device=obs.device).tolist()
    dx = torch.randint(0, 2 * pad + 1, (n,), device=obs.device).tolist()
    # one crop (a view) per sample, copied once by stack: 2-12x faster on a CPU than gathering every pixel
    # (scripts/bench/shift_speed.py), with the same crops
    return torch.stack([padded[i, :, y:y + h, x:x + w] for i, (y, x) in enumerate(zip(dy, dx))])

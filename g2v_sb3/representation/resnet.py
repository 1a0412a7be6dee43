"""Pre-activation ResNet trunks (He et al. 2016, "v2"), cut after their third block as grasp2vec's towers are.

The paper's towers are the first three blocks of ResNet-50 v2: a 7x7/2 stem, a 3x3/2 max pool, bottleneck blocks
[3, 4, 6] with strides [1, 2, 2], 1024 output channels at 1/16 of the input resolution. ``RESNET50`` is that
network; ``SMALL`` is the CPU default (basic blocks, narrower, and a stride of 4 so that a 64 px scene gives a
16 x 16 spatial map: objects in the bin are only ~10 px across). The trunk returns the last block's output *before*
the v2 network's final batch norm and ReLU, as the authors' ``block_layer3`` endpoint does; the embedding applies
the ReLU.

Example:
    >>> import torch
    >>> trunk = ResNetTrunk(SMALL)
    >>> trunk(torch.zeros(2, 3, 64, 64)).shape
    torch.Size([2, 128, 16, 16])
    >>> ResNetTrunk(RESNET50)(torch.zeros(1, 3, 64, 64)).shape
    torch.Size([1, 1024, 4, 4])
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import torch
from torch import nn

#: Batch-norm momentum of the authors' ResNet (TF decay 0.997), in PyTorch's convention.
BN_MOMENTUM = 0.003
BN_EPS = 1e-5


@dataclass(frozen=True)
class ResNetConfig:
    """The shape of a trunk.

    Attributes:
        stem_channels: output channels of the stem convolution.
        stem_kernel: its kernel size.
        stem_stride: its stride.
        stem_pool: whether a 3x3/2 max pool follows the stem.
        bottleneck: bottleneck blocks (1x1, 3x3, 1x1 with 4x expansion) rather than basic (3x3, 3x3).
        widths: the inner width of each of the three stages.
        blocks: the number of blocks of each stage.
        strides: the stride of each stage's first block.
    """

    stem_channels: int = 32
    stem_kernel: int = 3
    stem_stride: int = 2
    stem_pool: bool = False
    bottleneck: bool = False
    widths: tuple[int, int, int] = (32, 64, 128)
    blocks: tuple[int, int, int] = (1, 1, 1)
    strides: tuple[int, int, int] = (1, 2, 1)

    @property
    def out_channels(self) -> int:
        """Channels of the trunk's output (the embedding's dimension)."""
        return self.widths[-1] * (4 if self.bottleneck else 1)

    @property
    def stride(self) -> int:
        """Input pixels per output cell along each axis."""
        total = self.stem_stride * (2 if self.stem_pool else 1)
        for s in self.strides:
            total *= s
        return total

    def to_dict(self) -> dict[str, object]:
        """A JSON-able form (``ResNetConfig(**d)`` rebuilds it, after turning lists back into tuples)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> ResNetConfig:
        """The inverse of :meth:`to_dict`."""
        kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**kwargs)  # type: ignore[arg-type]


#: The CPU default: basic blocks, one per stage, 128-d, stride 4 (a 16 x 16 map from 64 px).
SMALL = ResNetConfig()
#: The paper's towers: the first three blocks of ResNet-50 v2 (1024-d, stride 16).
RESNET50 = ResNetConfig(stem_channels=64, stem_kernel=7, stem_stride=2, stem_pool=True, bottleneck=True,
                        widths=(64, 128, 256), blocks=(3, 4, 6), strides=(1, 2, 2))
#: ``SMALL`` at stride 2 (a 32 x 32 map from 64 px): for the scene tower of the ``small-s2`` architecture, whose
#: heatmaps are twice as fine; a training step costs ~2.7x the ``small`` one's.
SMALL_STRIDE2 = replace(SMALL, strides=(1, 1, 1))
CONFIGS = {"small": SMALL, "resnet50": RESNET50}


def _bn(channels: int) -> nn.BatchNorm2d:
    return nn.BatchNorm2d(channels, eps=BN_EPS, momentum=BN_MOMENTUM)


class PreActBasicBlock(nn.Module):
    """BN-ReLU-conv3x3, BN-ReLU-conv3x3, plus the shortcut (a strided 1x1 conv of the pre-activation when shapes
    change).
    """

    expansion = 1

    def __init__(self, in_channels: int, width: int, stride: int) -> None:
        super().__init__()
        out = width * self.expansion
        self.bn1 = _bn(in_channels)
        self.conv1 = nn.Conv2d(in_channels, width, 3, stride, 1, bias=False)
        self.bn2 = _bn(width)
        self.conv2 = nn.Conv2d(width, out, 3, 1, 1, bias=False)
        self.shortcut = (nn.Conv2d(in_channels, out, 1, stride, bias=False)
                         if stride != 1 or in_channels != out else None)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, C, H, W]`` -> ``[B, width, H / stride, W / stride]``."""
        pre = torch.relu(self.bn1(x))
        shortcut = x if self.shortcut is None else self.shortcut(pre)
        y = self.conv1(pre)
        y = self.conv2(torch.relu(self.bn2(y)))
        return y + shortcut


class PreActBottleneck(nn.Module):
    """BN-ReLU-conv1x1, BN-ReLU-conv3x3 (strided), BN-ReLU-conv1x1 to 4x the width, plus the shortcut."""

    expansion = 4

    def __init__(self, in_channels: int, width: int, stride: int) -> None:
        super().__init__()
        out = width * self.expansion
        self.bn1 = _bn(in_channels)
        self.conv1 = nn.Conv2d(in_channels, width, 1, bias=False)
        self.bn2 = _bn(width)
        self.conv2 = nn.Conv2d(width, width, 3, stride, 1, bias=False)
        self.bn3 = _bn(width)
        self.conv3 = nn.Conv2d(width, out, 1, bias=False)
        self.shortcut = (nn.Conv2d(in_channels, out, 1, stride, bias=False)
                         if stride != 1 or in_channels != out else None)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, C, H, W]`` -> ``[B, 4 width, H / stride, W / stride]``."""
        pre = torch.relu(self.bn1(x))
        shortcut = x if self.shortcut is None else self.shortcut(pre)
        y = self.conv1(pre)
        y = self.conv2(torch.relu(self.bn2(y)))
        y = self.conv3(torch.relu(self.bn3(y)))
        return y + shortcut


class ResNetTrunk(nn.Module):
    """Stem and three stages of a pre-activation ResNet; the output is the last block's sum, not yet activated.

    Args:
        config: the trunk's shape.
    """

    def __init__(self, config: ResNetConfig = SMALL) -> None:
        super().__init__()
        self.config = config
        c = config
        layers: list[nn.Module] = [nn.Conv2d(3, c.stem_channels, c.stem_kernel, c.stem_stride, c.stem_kernel // 2,
                                             bias=False)]
        if c.stem_pool:
            layers.append(nn.MaxPool2d(3, 2, 1))
        block = PreActBottleneck if c.bottleneck else PreActBasicBlock
        channels = c.stem_channels
        for width, n_blocks, stride in zip(c.widths, c.blocks, c.strides, strict=True):
            for k in range(n_blocks):
                layers.append(block(channels, width, stride if k == 0 else 1))
                channels = width * block.expansion
        self.layers = nn.Sequential(*layers)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                # The authors' variance-scaling initialisation (fan-in, gain 2) for ReLU networks.
                nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, 3, H, W]`` float images -> ``[B, out_channels, H / stride, W / stride]``."""
        return self.layers(x)

"""The three networks, in torch alone (no torchvision): AFFGA-Net, the triangle DeeplabV3+ and GG-CNN.

Shapes follow paper A (AFFGA-Net: region, K = 120 angle classes and width heads), paper B (the
improved DeeplabV3+) and the released GG-CNN. The ResNet backbone is written here so the
depth (18/34/50/101) is a parameter and a compact network trains and runs on a CPU.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from harness.contract import ANGLE_BINS


def _conv_bn_relu(cin: int, cout: int, kernel: int = 3, dilation: int = 1) -> nn.Sequential:
    padding = dilation * (kernel // 2)
    return nn.Sequential(nn.Conv2d(cin, cout, kernel, padding=padding, dilation=dilation, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class _Basic(nn.Module):
    expansion = 1

    def __init__(self, cin: int, planes: int, stride: int, dilation: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, planes, 3, stride, padding=dilation, dilation=dilation, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, padding=dilation, dilation=dilation, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.down = (nn.Sequential(nn.Conv2d(cin, planes, 1, stride, bias=False), nn.BatchNorm2d(planes))
                     if stride != 1 or cin != planes else nn.Identity())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.bn1(self.conv1(x)), inplace=True)
        return F.relu(self.bn2(self.conv2(out)) + self.down(x), inplace=True)


class _Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, cin: int, planes: int, stride: int, dilation: int) -> None:
        super().__init__()
        cout = planes * 4
        self.conv1 = nn.Conv2d(cin, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride, padding=dilation, dilation=dilation, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, cout, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(cout)
        self.down = (nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
                     if stride != 1 or cin != cout else nn.Identity())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.bn1(self.conv1(x)), inplace=True)
        out = F.relu(self.bn2(self.conv2(out)), inplace=True)
        return F.relu(self.bn3(self.conv3(out)) + self.down(x), inplace=True)


_RESNETS: dict[str, tuple[type[_Basic] | type[_Bottleneck], tuple[int, int, int, int]]] = {
    "resnet18": (_Basic, (2, 2, 2, 2)), "resnet34": (_Basic, (3, 4, 6, 3)),
            "resnet50": (_Bottleneck, (3, 4, 6, 3)), "resnet101": (_Bottleneck, (3, 4, 23, 3))}


class ResNet(nn.Module):
    """ResNet at output stride 16: layer4 keeps stride 1 and dilates, with multi-grid (1, 2, 4) x 2."""

    def __init__(self, depth: str = "resnet101", in_channels: int = 3) -> None:
        super().__init__()
        if depth not in _RESNETS:
            raise ValueError(f"unknown backbone {depth!r}; available: {', '.join(_RESNETS)}")
        block, layers = _RESNETS[depth]
        self.stem = nn.Sequential(nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False), nn.BatchNorm2d(64),
                                  nn.ReLU(inplace=True), nn.MaxPool2d(3, 2, 1))
        self._cin = 64
        self.layer1 = self._layer(block, 64, layers[0], 1, [1])
        self.layer2 = self._layer(block, 128, layers[1], 2, [1])
        self.layer3 = self._layer(block, 256, layers[2], 2, [1])
        self.layer4 = self._layer(block, 512, layers[3], 1, [2, 4, 8])
        self.low_channels = 64 * block.expansion
        self.high_channels = 512 * block.expansion

    def _layer(self, block, planes: int, count: int, stride: int, dilations: list[int]) -> nn.Sequential:
        blocks = []
        for index in range(count):
            blocks.append(block(self._cin, planes, stride if index == 0 else 1, dilations[index % len(dilations)]))
            self._cin = planes * block.expansion
        return nn.Sequential(*blocks)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        low = self.layer1(self.stem(x))
        return low, self.layer4(self.layer3(self.layer2(low)))


def _head(cin: int, first: int, mid: int, cout: int) -> nn.Sequential:
    """conv3x3-BN-ReLU-dropout(0.5), conv3x3-BN-ReLU-dropout(0.1), transposed conv x2, ReLU, 1x1 conv."""
    return nn.Sequential(_conv_bn_relu(cin, first), nn.Dropout(0.5), _conv_bn_relu(first, mid), nn.Dropout(0.1),
                         nn.ConvTranspose2d(mid, mid, 2, stride=2), nn.ReLU(inplace=True), nn.Conv2d(mid, cout, 1))


class AFFGANet(nn.Module):
    """AFFGA-Net as released: ResNet, HASP, two decoder paths, three heads, mixed upsampling.

    Outputs (logits; sigmoid at inference): confidence (1), angle bins (120), width (1), each at
    the input resolution. ``channels`` = 256 is the released width of HASP, decoders and heads;
    a compact network scales all of them down with it (the decoders and heads at 80 x 80 are
    most of the released network's arithmetic).
    """

    def __init__(self, backbone: str = "resnet101", angle_bins: int = ANGLE_BINS, channels: int = 256) -> None:
        super().__init__()
        self.backbone = ResNet(backbone)
        high = self.backbone.high_channels
        c = channels
        low = max(12, 48 * c // 256)
        self.r1 = nn.Sequential(_conv_bn_relu(high, 2 * c, 1))
        self.r6 = _conv_bn_relu(high, c, 3, 6)
        self.r12 = _conv_bn_relu(high, 2 * c, 3, 12)
        self.r18 = _conv_bn_relu(high, c, 3, 18)
        # "small" fuses with a 3x3 kernel: of the layouts the spec allows, the one that gives the
        # released network's 69.7 M parameters.
        self.small = nn.Sequential(_conv_bn_relu(3 * c, c, 3), nn.Dropout(0.5))
        self.big = nn.Sequential(_conv_bn_relu(3 * c, c, 1), nn.Dropout(0.5))
        self.all = nn.Sequential(_conv_bn_relu(6 * c, c, 1), nn.Dropout(0.5))
        self.low = _conv_bn_relu(self.backbone.low_channels, low, 1)
        self.confidence_fuse = _conv_bn_relu(c + low, c)
        self.confidence_head = _head(2 * c, c, c // 2, 1)
        self.angle_head = _head(c + low, c, c, angle_bins)
        self.width_head = _head(c + low, c, c // 2, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        size = x.shape[-2:]
        low, high = self.backbone(x)
        r1, r6, r12, r18 = self.r1(high), self.r6(high), self.r12(high), self.r18(high)
        small = self.small(torch.cat([r1, r6], 1))
        big = self.big(torch.cat([r12, r18], 1))
        everything = self.all(torch.cat([r1, r6, r12, r18], 1))
        low = self.low(low)

        def up(t: torch.Tensor) -> torch.Tensor:  # bilinear x4 to the low-level map
            return F.interpolate(t, size=low.shape[-2:], mode="bilinear", align_corners=False)

        confidence = self.confidence_fuse(torch.cat([up(small), low], 1))
        confidence = torch.cat([confidence, up(big)], 1)
        shared = torch.cat([up(everything), low], 1)
        outputs = []
        for head, features in ((self.confidence_head, confidence), (self.angle_head, shared),
                               (self.width_head, shared)):
            outputs.append(F.interpolate(head(features), size=size, mode="bilinear", align_corners=False))
        return outputs[0], outputs[1], outputs[2]


class TriangleNet(nn.Module):
    """Paper B's improved DeeplabV3+ as a feature extractor plus a three-output grasp predictor.

    The SPP has four parallel atrous branches at ``dilations`` (paper B's best: 1-2-4-6) plus
    image pooling; outputs: confidence (2-class logits), angle bins (multi-label logits), width.
    """

    def __init__(self, backbone: str = "resnet101", dilations: tuple[int, ...] = (1, 2, 4, 6),
                 angle_bins: int = ANGLE_BINS, channels: int = 256) -> None:
        super().__init__()
        self.backbone = ResNet(backbone)
        high = self.backbone.high_channels
        c = channels
        low = max(12, 48 * c // 256)
        self.spp = nn.ModuleList([_conv_bn_relu(high, c, 1 if d == 1 else 3, d) for d in dilations])
        self.pool = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(high, c, 1, bias=False), nn.ReLU(inplace=True))
        self.project = nn.Sequential(_conv_bn_relu(c * (len(dilations) + 1), c, 1), nn.Dropout(0.5))
        self.low = _conv_bn_relu(self.backbone.low_channels, low, 1)
        self.decoder = nn.Sequential(_conv_bn_relu(c + low, c), _conv_bn_relu(c, c))
        self.predictor = nn.Sequential(_conv_bn_relu(c, c // 2), _conv_bn_relu(c // 2, c // 2))
        self.confidence = nn.Conv2d(c // 2, 2, 1)
        self.angle = nn.Conv2d(c // 2, angle_bins, 1)
        self.width = nn.Conv2d(c // 2, 1, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        size = x.shape[-2:]
        low, high = self.backbone(x)
        pooled = F.interpolate(self.pool(high), size=high.shape[-2:], mode="nearest")
        features = self.project(torch.cat([branch(high) for branch in self.spp] + [pooled], 1))
        features = F.interpolate(features, size=low.shape[-2:], mode="bilinear", align_corners=False)
        features = self.predictor(self.decoder(torch.cat([features, self.low(low)], 1)))
        confidence, angle, width = (F.interpolate(head(features), size=size, mode="bilinear", align_corners=False)
                                    for head in (self.confidence, self.angle, self.width))
        return confidence, angle, width


class SubPixelTransposedConv(nn.Module):
    """A stride-s transposed convolution (kernel 3s, padding s) computed as a convolution plus pixel shuffle.

    Same weights and parameter count as ``nn.ConvTranspose2d(cin, cout, 3s, s, s)``, same output except
    the transposed convolution's output-padding row and column; a plain convolution runs about 3x faster on
    a CPU than the transposed one (measured, 16 -> 32 channels, 9 x 9, stride 3).
    """

    taps: torch.Tensor  # a buffer, registered in __init__

    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.stride = stride
        kernel = 3 * stride
        bound = 1.0 / (cout * kernel * kernel) ** 0.5
        self.weight = nn.Parameter(torch.empty(cin, cout, kernel, kernel).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(cout).uniform_(-bound, bound))
        taps = [[-stride * (j - 1) + q + stride for j in range(3)] for q in range(stride)]
        self.register_buffer("taps", torch.tensor(taps), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        cin, cout, s = self.weight.shape[0], self.weight.shape[1], self.stride
        rows = self.taps[:, :, None, None]
        cols = self.taps[None, None, :, :]
        kernel = self.weight[:, :, rows, cols]  # (cin, cout, phase_y, tap_y, phase_x, tap_x)
        kernel = kernel.permute(1, 2, 4, 0, 3, 5).reshape(cout * s * s, cin, 3, 3)
        return F.pixel_shuffle(F.conv2d(x, kernel, padding=1), s) + self.bias[None, :, None, None]


class GGCNN(nn.Module):
    """GG-CNN on a 300 x 300 depth image: quality, cos 2theta, sin 2theta, width (62,420 parameters)."""

    def __init__(self) -> None:
        super().__init__()
        self.encoder = nn.Sequential(nn.Conv2d(1, 32, 9, 3, 3), nn.ReLU(inplace=True), nn.Conv2d(32, 16, 5, 2, 2),
                                     nn.ReLU(inplace=True), nn.Conv2d(16, 8, 3, 2, 1), nn.ReLU(inplace=True))
        self.decoder = nn.Sequential(nn.ConvTranspose2d(8, 8, 3, 2, 1, 1), nn.ReLU(inplace=True),
                                     nn.ConvTranspose2d(8, 16, 5, 2, 2, 1), nn.ReLU(inplace=True),
                                     SubPixelTransposedConv(16, 32, 3), nn.ReLU(inplace=True))
        # The four 2 x 2 output convolutions (quality, cos 2theta, sin 2theta, width) as one four-channel
        # convolution: the same parameters, one pass over the 300 x 300 features instead of four.
        self.heads = nn.Conv2d(32, 4, 2)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        maps = F.interpolate(self.heads(self.decoder(self.encoder(x))), size=x.shape[-2:], mode="bilinear",
                             align_corners=False)
        return tuple(maps[:, k:k + 1] for k in range(4))


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())

"""Golden fixture: torchvision MobileNetV2 InvertedResidual, expand_ratio 6, 16 -> 16, stride 1 (residual)."""
from torchvision.models.mobilenetv2 import InvertedResidual

from pano_ref import export_module

block = InvertedResidual(16, 16, stride=1, expand_ratio=6)
export_module(__file__, block, seed=1003, inputs={"x": (2, 16, 8, 16)})

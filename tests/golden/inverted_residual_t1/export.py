"""Golden fixture: torchvision MobileNetV2 InvertedResidual, expand_ratio 1, 32 -> 16, stride 1
(MobileNetV2 features.1, no residual)."""
from torchvision.models.mobilenetv2 import InvertedResidual

from pano_ref import export_module

block = InvertedResidual(32, 16, stride=1, expand_ratio=1)
export_module(__file__, block, seed=1004, inputs={"x": (2, 32, 8, 16)})

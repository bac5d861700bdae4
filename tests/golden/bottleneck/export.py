"""Golden fixture: torchvision v1.5 Bottleneck, inplanes 32, planes 8 (-> 32 out), stride 2, with downsample."""
from torch import nn
from torchvision.models.resnet import Bottleneck, conv1x1

from pano_ref import export_module

downsample = nn.Sequential(conv1x1(32, 32, 2), nn.BatchNorm2d(32))
block = Bottleneck(32, 8, stride=2, downsample=downsample)
export_module(__file__, block, seed=1002, inputs={"x": (2, 32, 8, 16)})

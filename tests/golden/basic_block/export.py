"""Golden fixture: torchvision BasicBlock 16 -> 32, stride 2, with downsample (conv1x1 + BN)."""
from torch import nn
from torchvision.models.resnet import BasicBlock, conv1x1

from pano_ref import export_module

downsample = nn.Sequential(conv1x1(16, 32, 2), nn.BatchNorm2d(32))
block = BasicBlock(16, 32, stride=2, downsample=downsample)
export_module(__file__, block, seed=1001, inputs={"x": (2, 16, 8, 16)})

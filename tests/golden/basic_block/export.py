"""Golden fixture: torchvision BasicBlock 16 -> 32, stride 2, with downsample (conv1x1 + BN)."""
import os
import sys

sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from pano_ref import *  # noqa: E402,F401,F403

from torchvision.models.resnet import BasicBlock, conv1x1  # noqa: E402

gen = torch.Generator().manual_seed(1001)
block = BasicBlock(16, 32, stride=2, downsample=nn.Sequential(conv1x1(16, 32, 2), nn.BatchNorm2d(32)))
randomize_params(block, gen)
randomize_bn(block, gen)
x = torch.randn(2, 16, 8, 16, generator=gen)
y = run_double(block, x)
t = {"input.x": x, "output.y": y}
t.update(state_dict_tensors(block))
save_fixture(HERE, t, {"case": "basic_block"})

"""Golden fixture: torchvision v1.5 Bottleneck, inplanes 32, planes 8 (-> 32 out), stride 2, with downsample."""
import os
import sys

sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from pano_ref import *  # noqa: E402,F401,F403

from torchvision.models.resnet import Bottleneck, conv1x1  # noqa: E402

gen = torch.Generator().manual_seed(1002)
block = Bottleneck(32, 8, stride=2, downsample=nn.Sequential(conv1x1(32, 32, 2), nn.BatchNorm2d(32)))
randomize_params(block, gen)
randomize_bn(block, gen)
x = torch.randn(2, 32, 8, 16, generator=gen)
y = run_double(block, x)
t = {"input.x": x, "output.y": y}
t.update(state_dict_tensors(block))
save_fixture(HERE, t, {"case": "bottleneck"})

"""Golden fixture: torchvision MobileNetV2 InvertedResidual, expand_ratio 6, 16 -> 16, stride 1 (residual)."""
import os
import sys

sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from pano_ref import *  # noqa: E402,F401,F403

from torchvision.models.mobilenetv2 import InvertedResidual  # noqa: E402

gen = torch.Generator().manual_seed(1003)
block = InvertedResidual(16, 16, stride=1, expand_ratio=6)
randomize_params(block, gen)
randomize_bn(block, gen)
x = torch.randn(2, 16, 8, 16, generator=gen)
y = run_double(block, x)
t = {"input.x": x, "output.y": y}
t.update(state_dict_tensors(block))
save_fixture(HERE, t, {"case": "inverted_residual_t6"})

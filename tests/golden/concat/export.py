"""Golden fixture: fusion module 'cat' (se=False) of spec 1.5 at C = 32; inputs [2,32,4,8]."""
import os
import sys

sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from pano_ref import *  # noqa: E402,F401,F403


gen = torch.Generator().manual_seed(1013)
mod = make_fusion("cat", 32, False)
randomize_params(mod, gen)
randomize_bn(mod, gen)
equi = torch.randn(2, 32, 4, 8, generator=gen)
c2e = torch.randn(2, 32, 4, 8, generator=gen)
y = run_double(mod, equi, c2e)
t = {"input.equi": equi, "input.c2e": c2e, "output.y": y}
t.update(state_dict_tensors(mod))
save_fixture(HERE, t, {"case": "concat"})

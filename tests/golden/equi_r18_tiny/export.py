"""Golden fixture: Equi R18 (spec 1.3) at 64x128, batch 1, eval mode, weights by the README formula."""
import os
import sys

sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from pano_ref import *  # noqa: E402,F401,F403

export_network(HERE, Equi(18, 64, 128), 2001, "equi_r18_tiny")

"""Golden fixture: UniFuse MobileNetV2, Concat fusion (spec 1.4/1.5) at 64x128, batch 1, eval mode,
weights by the README formula."""
import os
import sys

sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from pano_ref import *  # noqa: E402,F401,F403

export_network(HERE, UniFuse(2, 64, 128, fusion_type="cat", se_in_fusion=False), 2003, "unifuse_mv2_cat_tiny")

"""Golden fixture: UniFuse MobileNetV2, Concat fusion (UniFuse `networks/unifuse.py::UniFuse`) at 64x128, batch 1, eval mode,
weights by the README formula."""
from pano_ref import UniFuseNet, export_network

export_network(__file__, UniFuseNet("mobilenetv2", 64, "cat", squeeze_excite=False), seed=2003)

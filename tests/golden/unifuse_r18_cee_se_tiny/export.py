"""Golden fixture: UniFuse R18, CEE fusion with SE (UniFuse `networks/unifuse.py::UniFuse`) at 64x128, batch 1, eval mode,
weights by the README formula."""
from pano_ref import UniFuseNet, export_network

export_network(__file__, UniFuseNet("resnet18", 64, "cee", squeeze_excite=True), seed=2002)

"""Golden fixture: Equi R18 (UniFuse `networks/equi.py::Equi`) at 64x128, batch 1, eval mode, weights by the README formula."""
from pano_ref import EquiNet, export_network

export_network(__file__, EquiNet("resnet18"), seed=2001)

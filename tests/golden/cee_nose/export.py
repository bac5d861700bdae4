"""Golden fixture: CEE fusion without squeeze-and-excitation (UniFuse `networks/layers.py::CEELayer`) at C = 32."""
from pano_ref import FUSION_INPUTS, CeeFusion, export_module

export_module(__file__, CeeFusion(32, squeeze_excite=False), seed=1012, inputs=FUSION_INPUTS)

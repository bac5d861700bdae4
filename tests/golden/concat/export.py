"""Golden fixture: Concat fusion (UniFuse `networks/layers.py::Concat`) at C = 32."""
from pano_ref import FUSION_INPUTS, ConcatFusion, export_module

export_module(__file__, ConcatFusion(32), seed=1013, inputs=FUSION_INPUTS)

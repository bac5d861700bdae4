"""Golden fixture: BiProj fusion (UniFuse `networks/layers.py::BiProj`) at C = 32."""
from pano_ref import FUSION_INPUTS, BiProjFusion, export_module

export_module(__file__, BiProjFusion(32), seed=1014, inputs=FUSION_INPUTS)

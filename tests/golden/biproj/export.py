"""Golden fixture: BiProj fusion (spec 1.5) at C = 32."""
from pano_ref import FUSION_INPUTS, BiProjFusion, export_module

export_module(__file__, BiProjFusion(32), seed=1014, inputs=FUSION_INPUTS)

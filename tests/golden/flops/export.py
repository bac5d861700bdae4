"""FLOP goldens for `pano info`: forward FLOPs of one sample of whole networks, counted by
`torch.utils.flop_counter.FlopCounterMode` on the networks of pano_ref (eval mode, batch 1,
float32, CPU, random inputs), written to flops.json. The counter counts two FLOPs per
multiply-add of every convolution and matrix product (the six cube faces included) and
nothing for BatchNorm, activations, pooling, upsampling or grid_sample.

It also asserts the trainable parameter counts of the reference's networks (UniFuse
`networks/equi.py::Equi`, `networks/unifuse.py::UniFuse`, read off the reference modules under
PyTorch; they do not depend on the input size, so those networks are built at 64x128).
"""
import json
import os

import torch
from torch.utils.flop_counter import FlopCounterMode

from pano_ref import EquiNet, UniFuseNet, case_dir, trainable_params

# (net, backbone, fusion, squeeze_excite, height): the rows the Rust test checks; the paper's
# R18 models at both sizes, then every fusion kind and backbone family at 256x512
FLOP_CASES = [
    ("unifuse", "resnet18", "cee", True, 512),
    ("unifuse", "resnet18", "cee", True, 256),
    ("equi", "resnet18", None, None, 512),
    ("equi", "resnet18", None, None, 256),
    ("unifuse", "resnet18", "cee", False, 256),
    ("unifuse", "resnet18", "cat", False, 256),
    ("unifuse", "resnet18", "biproj", False, 256),
    ("unifuse", "resnet34", "cee", True, 256),
    ("unifuse", "mobilenetv2", "cee", True, 256),
    ("unifuse", "mobilenetv2", "cat", False, 256),
    ("equi", "resnet50", None, None, 256),
    ("equi", "mobilenetv2", None, None, 256),
]

# the reference networks' counts: (net, backbone, fusion, squeeze_excite) -> trainable parameters
SPEC_PARAMS = [
    ("equi", "resnet18", None, None, 14_327_217),
    ("unifuse", "resnet18", "cee", True, 30_263_281),
    ("unifuse", "resnet18", "cee", False, 30_087_153),
    ("unifuse", "resnet18", "cat", False, 26_208_241),
    ("unifuse", "resnet18", "biproj", False, 31_848_438),
    ("equi", "resnet34", None, None, 24_435_377),
    ("unifuse", "resnet34", "cee", True, 50_479_601),
    ("equi", "resnet50", None, None, 32_520_113),
    ("unifuse", "resnet50", "cee", True, 131_301_617),
    ("equi", "mobilenetv2", None, None, 4_003_953),
    ("unifuse", "mobilenetv2", "cee", True, 7_349_489),
]


def build(net, backbone, fusion, squeeze_excite, height):
    if net == "equi":
        return EquiNet(backbone)
    return UniFuseNet(backbone, height, fusion, squeeze_excite)


for net, backbone, fusion, se, expected in SPEC_PARAMS:
    got = trainable_params(build(net, backbone, fusion, se, 64))
    assert got == expected, (net, backbone, fusion, se, got, expected)
print(f"trainable parameters of the {len(SPEC_PARAMS)} reference networks match")

rows = []
gen = torch.Generator().manual_seed(4001)
for net, backbone, fusion, se, height in FLOP_CASES:
    model = build(net, backbone, fusion, se, height).eval()
    equi = torch.randn(1, 3, height, 2 * height, generator=gen)
    cube = torch.randn(1, 3, height // 2, 3 * height, generator=gen)
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        model(equi, cube)
    row = {"net": net, "backbone": backbone}
    if net == "unifuse":
        row.update(fusion=fusion, se=se)
    row.update(height=height, flops=counter.get_total_flops())
    print(f"{row}: {row['flops'] / 1e9:.3f} GFLOP")
    rows.append(row)

header = {
    "generator": "tests/golden/flops/export.py",
    "torch": torch.__version__.split("+")[0],
    "counter": "torch.utils.flop_counter.FlopCounterMode, forward, batch 1",
}
with open(os.path.join(case_dir(__file__), "flops.json"), "w") as f:
    f.write(json.dumps(header)[:-1] + ', "cases": [\n')  # one case per line
    f.write(",\n".join(json.dumps(row) for row in rows))
    f.write("\n]}\n")
print("wrote flops/flops.json")

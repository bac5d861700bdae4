"""Golden fixture: checkpoint container formats of the released UniFuse models.

Writes the same small dict three ways:
  legacy.pth       torch.save(..., _use_new_zipfile_serialization=False): the pre-1.6 legacy
                   format PyTorch 1.4 wrote (magic number, protocol, sys_info, pickled object,
                   storage keys, raw storages), storage location tag "cpu".
  legacy_cuda.pth  the same legacy format, but every storage tagged with location "cuda:0",
                   as the trainer's save_model wrote it from a GPU model (bytes of the tensors
                   identical; a loader must map cuda:N -> CPU).
  zip.pth          torch.save(...) default zip serialization (PyTorch >= 1.6).
The legacy files are not byte-reproducible: legacy storage keys are str(storage._cdata), i.e.
memory addresses (as in the real checkpoints), and storages are written in sorted-key order,
which need not be the pickle order. Their decoded content is reproducible.
and values.json with every entry (tensors with dtype, shape and row-major data; plain values
as-is) so a test can check all three files decode to the same numbers.

The dict mimics trainer.save_model: state-dict tensors with real UniFuse key names (float32,
plus one int64 0-dim num_batches_tracked, the 0-dim max_depth and one tiny sample_grid),
then the plain values layers/height/width/dataset/net/fusion/se_in_fusion.
"""
import json
import os
from collections import OrderedDict

import torch

from pano_ref import case_dir

HERE = case_dir(__file__)

gen = torch.Generator().manual_seed(3001)


def r(*shape):
    return torch.randn(*shape, generator=gen)


obj = OrderedDict()
obj["equi_encoder.conv1.weight"] = r(4, 3, 3, 3)
obj["equi_encoder.bn1.weight"] = 1.0 + 0.1 * r(4)
obj["equi_encoder.bn1.bias"] = 0.1 * r(4)
obj["equi_encoder.bn1.running_mean"] = 0.1 * r(4)
obj["equi_encoder.bn1.running_var"] = 0.5 + torch.rand(4, generator=gen)
obj["equi_encoder.bn1.num_batches_tracked"] = torch.tensor(12345, dtype=torch.int64)
obj["equi_decoder.0.res_conv1.weight"] = r(2, 4, 1, 1)
obj["equi_decoder.1.conv.conv.weight"] = r(2, 2, 3, 3)
obj["equi_decoder.1.conv.conv.bias"] = r(2)
obj["equi_decoder.15.conv.weight"] = r(1, 2, 3, 3)
obj["equi_decoder.15.conv.bias"] = r(1)
obj["projectors.0.sample_grid"] = r(1, 1, 2, 4, 3)
obj["max_depth"] = torch.tensor(10.0)
obj["layers"] = 18
obj["height"] = 64
obj["width"] = 128
obj["dataset"] = "matterport3d"
obj["net"] = "UniFuse"
obj["fusion"] = "cee"
obj["se_in_fusion"] = True

torch.save(obj, os.path.join(HERE, "legacy.pth"), _use_new_zipfile_serialization=False)
torch.save(obj, os.path.join(HERE, "zip.pth"))


# legacy format with storages tagged "cuda:0" (what a GPU-trained checkpoint records)
def _cuda_tag(o):
    if isinstance(o, (torch.UntypedStorage, torch.TypedStorage)) and o.device.type == "cpu":
        return "cuda:0"
    return None


def _no_deserialize(o, location):
    return None


torch.serialization.register_package(1, _cuda_tag, _no_deserialize)
torch.save(obj, os.path.join(HERE, "legacy_cuda.pth"), _use_new_zipfile_serialization=False)
torch.serialization._package_registry[:] = [
    e for e in torch.serialization._package_registry if e[1] is not _cuda_tag
]

values = OrderedDict()
for k, v in obj.items():
    if isinstance(v, torch.Tensor):
        values[k] = {
            "dtype": str(v.dtype).replace("torch.", ""),
            "shape": list(v.shape),
            "data": [x.item() for x in v.flatten()],
        }
    else:
        values[k] = v
with open(os.path.join(HERE, "values.json"), "w") as f:
    f.write("{\n" + ",\n".join(f" {json.dumps(k)}: {json.dumps(v)}" for k, v in values.items()) + "\n}\n")

# self-check: all three decode to the same numbers
for name in ("legacy.pth", "legacy_cuda.pth", "zip.pth"):
    back = torch.load(os.path.join(HERE, name), map_location="cpu", weights_only=False)
    assert list(back.keys()) == list(obj.keys()), name
    for k, v in obj.items():
        if isinstance(v, torch.Tensor):
            assert back[k].dtype == v.dtype and torch.equal(back[k], v), (name, k)
        else:
            assert back[k] == v and type(back[k]) is type(v), (name, k)
    print(f"wrote legacy_pth/{name} ({os.path.getsize(os.path.join(HERE, name))} bytes), reloads OK")
print("wrote legacy_pth/values.json")

"""PyTorch reference modules and the fixture-writing helpers of the golden cases.

Provenance. The modules follow the paper (Jiang et al., "UniFuse: Unidirectional Fusion for
360° Panorama Depth Estimation", RA-L 2021) and the behaviour of its reference code
(github.com/alibaba/UniFuse-Unidirectional-Fusion), written from a description of that
behaviour in prose and formulas (each section below names the reference file and function it
matches) and structured like the project's own Rust port (`crates/geometry/src/cube.rs`,
`crates/model/src/{decoder,fusion,net}.rs`), using only torch, numpy and torchvision's
`resnet*`, `mobilenet_v2` (`weights=None`), `BasicBlock`, `Bottleneck` and
`InvertedResidual`. No code of the UniFuse repository is used: it was read only to make sure
that these modules do not follow it. What the two necessarily share is what the reference's
behaviour fixes: the arithmetic, and the state-dict key names (as UniFuse
`trainer.py::Trainer.save_model` writes them), which the Rust import must read.

Every `<case>/export.py` imports this file; run them through `export_all.py`, which puts this
folder on the module path (see README.md):
    .venv/bin/python tests/golden/export_all.py [case ...]
`tests/benches/compare.py` (PyTorch's side of `cargo xtask bench compare`) imports it too, for
its networks.
"""

import json
import math
import os
from collections import namedtuple

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision
from safetensors.torch import save_file

GOLDEN_DIR = os.path.dirname(os.path.abspath(__file__))

torch.use_deterministic_algorithms(True)
torch.set_num_threads(1)


# --------------------------------------------------------------------------------------
# Writing fixtures
# --------------------------------------------------------------------------------------


def case_dir(export_py):
    """The case folder of an `export.py` (pass `__file__`)."""
    return os.path.dirname(os.path.abspath(export_py))


def state_dict_tensors(module, prefix="weights."):
    """State dict of `module` as float32 tensors under `prefix`, num_batches_tracked skipped."""
    out = {}
    for k, v in module.state_dict().items():
        if k.endswith("num_batches_tracked"):
            continue
        out[prefix + k] = v.detach().to(torch.float32).contiguous().clone()
    return out


def save_fixture(folder, tensors, meta=None):
    """Write `fixture.safetensors` (all float32, contiguous) into `folder`."""
    clean = {}
    for k, v in tensors.items():
        clean[k] = v.detach().to(torch.float32).contiguous().clone()
    info = {"torch": torch.__version__.split("+")[0], "generator": "export.py"}
    if meta:
        info.update({k: str(v) for k, v in meta.items()})
    # one metadata entry: safetensors writes a multi-entry metadata map in random order,
    # which would make the file bytes differ between runs.
    metadata = {"info": json.dumps(info, sort_keys=True)}
    path = os.path.join(folder, "fixture.safetensors")
    save_file(clean, path, metadata=metadata)
    size = os.path.getsize(path)
    print(f"wrote {os.path.relpath(path, GOLDEN_DIR)} ({size / 1024:.1f} KiB, {len(clean)} tensors)")
    return path


def randomize_bn(module, gen):
    """Give every BatchNorm2d non-trivial affine params and running stats (seeded)."""
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.BatchNorm2d):
                c = m.num_features
                m.weight.copy_(1.0 + 0.2 * torch.randn(c, generator=gen))
                m.bias.copy_(0.2 * torch.randn(c, generator=gen))
                m.running_mean.copy_(0.3 * torch.randn(c, generator=gen))
                m.running_var.copy_(0.5 + torch.rand(c, generator=gen))
                m.num_batches_tracked.fill_(7)


def randomize_params(module, gen):
    """Overwrite every conv/linear weight & bias with seeded normals (weights ·sqrt(2/fan_in))."""
    bn_params = {
        f"{name}.{p}" for name, m in module.named_modules() if isinstance(m, nn.BatchNorm2d)
        for p in ("weight", "bias")
    }
    with torch.no_grad():
        for name, p in module.named_parameters():
            if p.dim() >= 2:
                fan_in = p[0].numel()
                p.copy_(torch.randn(p.shape, generator=gen) * math.sqrt(2.0 / fan_in))
            elif name not in bn_params:
                p.copy_(0.1 * torch.randn(p.shape, generator=gen))


def run_double(module, *inputs):
    """Run an eval-mode module in float64 on float32 inputs; return its float32 output."""
    module = module.eval().double()
    with torch.no_grad():
        return module(*[x.double() for x in inputs]).float()


# the inputs of every fusion-module case
FUSION_INPUTS = {"equi": (2, 32, 4, 8), "c2e": (2, 32, 4, 8)}


def export_module(export_py, module, seed, inputs):
    """A module case: seeded weights, then BatchNorm statistics, then the `inputs` (name → shape,
    seeded normals drawn in that order), all from one generator; the float64 eval-mode output
    `output.y`; and the state dict under `weights.`."""
    gen = torch.Generator().manual_seed(seed)
    randomize_params(module, gen)
    randomize_bn(module, gen)
    xs = {name: torch.randn(*shape, generator=gen) for name, shape in inputs.items()}
    tensors = {f"input.{name}": x for name, x in xs.items()}
    tensors["output.y"] = run_double(module, *xs.values())
    tensors.update(state_dict_tensors(module))
    folder = case_dir(export_py)
    save_fixture(folder, tensors, {"case": os.path.basename(folder)})


# --------------------------------------------------------------------------------------
# Decoder pieces: the behaviour of UniFuse `networks/layers.py::{Conv3x3, ConvBlock, upsample}`;
# key names `conv.weight` / `conv.conv.weight` as in the reference's state dicts
# --------------------------------------------------------------------------------------


class Conv3x3(nn.Module):
    """3×3 convolution with bias on a zero-padded input (one pixel each side), stride 1."""

    def __init__(self, cin, cout):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 3)

    def forward(self, x):
        return self.conv(F.pad(x, (1, 1, 1, 1)))


class ConvElu(nn.Module):
    """`Conv3x3` then ELU(alpha=1); the decoder has no BatchNorm."""

    def __init__(self, cin, cout):
        super().__init__()
        self.conv = Conv3x3(cin, cout)

    def forward(self, x):
        return F.elu(self.conv(x))


def upsample(x):
    """Nearest-neighbour upsampling by 2."""
    return F.interpolate(x, scale_factor=2, mode="nearest")


# --------------------------------------------------------------------------------------
# Fusion modules: the behaviour of UniFuse `networks/layers.py::{SELayer, CEELayer, Concat,
# BiProj}`, structured like crates/model/src/fusion.rs
# --------------------------------------------------------------------------------------

SE_REDUCTION = 16


class SqueezeExcite(nn.Module):
    """Channel gate: sigmoid(W2·relu(W1·mean_hw(x))) scales each channel; W1 is
    `width // 16 × width`, W2 its transpose shape, no biases. Keys `fc.0`, `fc.2`."""

    def __init__(self, width):
        super().__init__()
        hidden = width // SE_REDUCTION
        self.fc = nn.Sequential(
            nn.Linear(width, hidden, bias=False), nn.ReLU(), nn.Linear(hidden, width, bias=False)
        )

    def forward(self, x):
        gate = torch.sigmoid(self.fc(F.adaptive_avg_pool2d(x, 1).flatten(1)))  # [b, width]
        return x * gate[:, :, None, None]


class CeeFusion(nn.Module):
    """CEE: the cube feature, modulated by a residual computed from both, is concatenated
    after the equirect one, optionally gated by `SqueezeExcite`, and squeezed back to C:
        r   = relu(bn1(conv1x1(cat[equi, c2e])))           # 2C -> C
        x   = cat[equi, c2e + bn2(conv3x3(r))]             # 2C
        out = relu(conv1x1(se(x) or x))                    # 2C -> C
    All convolutions without bias."""

    def __init__(self, channels, squeeze_excite):
        super().__init__()
        c = channels
        self.res_conv1 = nn.Conv2d(2 * c, c, 1, bias=False)
        self.res_bn1 = nn.BatchNorm2d(c)
        self.res_conv2 = nn.Conv2d(c, c, 3, padding=1, bias=False)
        self.res_bn2 = nn.BatchNorm2d(c)
        self.selayer = SqueezeExcite(2 * c) if squeeze_excite else None
        self.conv = nn.Conv2d(2 * c, c, 1, bias=False)

    def forward(self, equi, c2e):
        r = F.relu(self.res_bn1(self.res_conv1(torch.cat([equi, c2e], 1))))
        x = torch.cat([equi, c2e + self.res_bn2(self.res_conv2(r))], 1)
        if self.selayer is not None:
            x = self.selayer(x)
        return F.relu(self.conv(x))


class ConcatFusion(nn.Module):
    """relu(conv1x1(cat[equi, c2e])), 2C -> C, no bias."""

    def __init__(self, channels):
        super().__init__()
        self.conv = nn.Conv2d(2 * channels, channels, 1, bias=False)

    def forward(self, equi, c2e):
        return F.relu(self.conv(torch.cat([equi, c2e], 1)))


class BiProjFusion(nn.Module):
    """The equirect half of BiFuse's bi-projection fusion:
        e = relu(conv3x3_e2c(equi)),  c = relu(conv3x3_c2e(c2e))
        out = equi + c · sigmoid(conv1x1_mask(cat[e, c]))
    Convolutions with bias; keys `conv_c2e.0`, `conv_e2c.0`, `conv_mask.0` (the reference's names),
    registered in that order."""

    def __init__(self, channels):
        super().__init__()
        c = channels
        self.conv_c2e = nn.Sequential(nn.Conv2d(c, c, 3, padding=1))
        self.conv_e2c = nn.Sequential(nn.Conv2d(c, c, 3, padding=1))
        self.conv_mask = nn.Sequential(nn.Conv2d(2 * c, 1, 1))

    def forward(self, equi, c2e):
        e = F.relu(self.conv_e2c(equi))
        c = F.relu(self.conv_c2e(c2e))
        return equi + c * torch.sigmoid(self.conv_mask(torch.cat([e, c], 1)))


def fusion_module(kind, channels, squeeze_excite):
    """The fusion module `kind` ("cee", "cat", "biproj"); only CEE uses `squeeze_excite`."""
    if kind == "cee":
        return CeeFusion(channels, squeeze_excite)
    if kind == "cat":
        return ConcatFusion(channels)
    if kind == "biproj":
        return BiProjFusion(channels)
    raise ValueError(f"unknown fusion {kind!r}")


# --------------------------------------------------------------------------------------
# C2E: the behaviour of UniFuse `networks/layers.py::Cube2Equirec`: face ids and
# face coordinates per ERP pixel, then a 5-D grid_sample.
# The per-pixel loops follow crates/geometry/src/cube.rs::{face_type, face_uv}.
# --------------------------------------------------------------------------------------

UP, DOWN = 4, 5  # faces 0..3 are the side faces F R B L, at longitude k·90°


def face_ids(h, w):
    """Face index (0..5 = F R B L U D) of every pixel of an h × w ERP grid, [h, w] int.

    Column bands of width w/4 hold F R B L, shifted right by 3w/8 (integer division); a band
    column at t = (−π + 2π·i/(w/4 − 1))/4 (i = its index in the band) has its U/D border
    j = h/2 − round(atan(cos t)·h/π) (round half to even): rows above j are U, the mirrored
    rows D (D wins where both hold)."""
    band, shift = w // 4, 3 * w // 8
    border = []
    for i in range(band):
        t = (-math.pi if band == 1 else -math.pi + 2 * math.pi * i / (band - 1)) / 4
        border.append(h // 2 - round(math.atan(math.cos(t)) * h / math.pi))
    ids = np.empty((h, w), dtype=np.int64)
    for row in range(h):
        for col in range(w):
            unshifted = (col - shift) % w
            j = border[unshifted % band]
            if h - 1 - row < j:
                ids[row, col] = DOWN
            elif row < j:
                ids[row, col] = UP
            else:
                ids[row, col] = unshifted // band
    return ids


def face_uv(ids):
    """Face coordinates (u, v) in [−1, 1] of every pixel centre for the faces of `ids`, [h, w, 2].

    lon = ((col + ½)/w − ½)·2π, lat = −((row + ½)/h − ½)·π; side face k, with a = lon − kπ/2:
    (½·tan a, −½·tan(lat)/cos a); U: c = ½·tan(π/2 − lat), (c·sin lon, c·cos lon);
    D: c = ½·tan(π/2 − |lat|), (c·sin lon, −c·cos lon); both clamped to [−½, ½], then doubled."""
    h, w = ids.shape
    uv = np.empty((h, w, 2))
    for row in range(h):
        lat = -((row + 0.5) / h - 0.5) * math.pi
        for col in range(w):
            lon = ((col + 0.5) / w - 0.5) * 2 * math.pi
            face = int(ids[row, col])
            if face == UP:
                c = 0.5 * math.tan(math.pi / 2 - lat)
                u, v = c * math.sin(lon), c * math.cos(lon)
            elif face == DOWN:
                c = 0.5 * math.tan(math.pi / 2 - abs(lat))
                u, v = c * math.sin(lon), -c * math.cos(lon)
            else:
                a = lon - math.pi * face / 2
                u, v = 0.5 * math.tan(a), -0.5 * math.tan(lat) / math.cos(a)
            uv[row, col] = (min(max(u, -0.5), 0.5) * 2, min(max(v, -0.5), 0.5) * 2)
    return uv


class CubeToErp:
    """C2E of a cube strip [B, C, n, 6n] (faces F R B L U D) to the ERP grid [B, C, 2n, 4n].

    The strip is read as a volume [B, C, 6, n, n] (depth = face) and sampled trilinearly at
    (u, v, face/2.5 − 1) with border padding and align_corners=True, which lands exactly on
    the face's slice: bilinear sampling inside the face."""

    def __init__(self, face_w):
        self.face_w = face_w
        self.face_id = face_ids(2 * face_w, 4 * face_w)
        depth = self.face_id[..., None] / 2.5 - 1
        self.grid = torch.from_numpy(np.concatenate([face_uv(self.face_id), depth], -1))  # f64

    def __call__(self, strip):
        b, c, n, width = strip.shape
        assert n == self.face_w and width == 6 * n, (strip.shape, self.face_w)
        volume = strip.reshape(b, c, n, 6, n).permute(0, 1, 3, 2, 4)  # [b, c, face, row, col]
        grid = self.grid.to(strip.dtype).expand(b, 1, *self.grid.shape)
        out = F.grid_sample(volume, grid, mode="bilinear", padding_mode="border", align_corners=True)
        return out[:, :, 0]


def faces_to_strip(faces, batch):
    """[6B, C, n, n] (face-major batch, face·B + b) -> strip [B, C, n, 6n]."""
    _, c, n, _ = faces.shape
    return faces.reshape(6, batch, c, n, n).permute(1, 2, 3, 0, 4).reshape(batch, c, n, 6 * n)


def strip_to_faces(strip):
    """Strip [B, C, n, 6n] -> [6B, C, n, n] (face-major batch, face·B + b)."""
    b, c, n, _ = strip.shape
    return strip.reshape(b, c, n, 6, n).permute(3, 0, 1, 2, 4).reshape(6 * b, c, n, n)


# --------------------------------------------------------------------------------------
# Encoders: as UniFuse `networks/{resnet,mobilenet}.py` split them, from torchvision
# --------------------------------------------------------------------------------------

ENCODER_CHANNELS = {
    "resnet18": (64, 64, 128, 256, 512),
    "resnet34": (64, 64, 128, 256, 512),
    "resnet50": (64, 256, 512, 1024, 2048),
    "resnet101": (64, 256, 512, 1024, 2048),
    "mobilenetv2": (16, 24, 32, 96, 320),
}

# MobileNetV2 `features` index where each skip feature's stage ends (UniFuse
# `networks/mobilenet.py`: features 0-1, 2-3, 4-6, 7-13, 14-17)
MOBILENET_STAGE_ENDS = (2, 4, 7, 14, 18)


def encoder(backbone):
    """A `ENCODER_CHANNELS` backbone (project names), without pretrained weights or head."""
    if backbone == "mobilenetv2":
        net = torchvision.models.mobilenet_v2(weights=None)
        net.features = net.features[: MOBILENET_STAGE_ENDS[-1]]  # drop the 1×1 conv to 1280
        del net.classifier
    else:
        net = getattr(torchvision.models, backbone)(weights=None)
        del net.avgpool, net.fc
    return net


def skip_features(net, x):
    """The five skip features feat0..feat4 (strides 2..32) of an `encoder` on x."""
    if hasattr(net, "features"):
        starts = (0,) + MOBILENET_STAGE_ENDS[:-1]
        stages = [net.features[a:b] for a, b in zip(starts, MOBILENET_STAGE_ENDS)]
    else:
        stem = nn.Sequential(net.conv1, net.bn1, net.relu)  # feat0 is taken before the max-pool
        stages = [stem, nn.Sequential(net.maxpool, net.layer1), net.layer2, net.layer3, net.layer4]
    feats = []
    for stage in stages:
        x = stage(x)
        feats.append(x)
    return feats


# --------------------------------------------------------------------------------------
# Decoder and whole networks: the behaviour of UniFuse `networks/equi.py::Equi` and
# `networks/unifuse.py::UniFuse`, structured like crates/model/src/{decoder,net}.rs
# --------------------------------------------------------------------------------------

DECODER_CHANNELS = (16, 32, 64, 128, 256)
MAX_DEPTH = 10.0  # the reference's frozen `max_depth`; not in these state dicts

Level = namedtuple("Level", "fusion deconv upconv")


class Decoder(nn.ModuleList):
    """The `equi_decoder` ModuleList: per level k = 4..0 (skip feature k), its fusion module
    (UniFuse only), `deconv` on cat[x, skip] (k < 4) and `upconv`, then the full-resolution
    `ConvElu(16, 16)` and the `Conv3x3(16, 1)` depth head. Appending in that order gives the
    reference's `equi_decoder.<i>` indices."""

    def __init__(self, enc, fusion=None, squeeze_excite=False):
        super().__init__()
        dec = DECODER_CHANNELS
        self.levels = [None] * 5  # a plain list: the modules are not registered twice
        for k in reversed(range(5)):
            fuse = self._add(fusion_module(fusion, enc[k], squeeze_excite)) if fusion else None
            deconv = self._add(ConvElu(dec[k + 1] + enc[k], dec[k + 1])) if k < 4 else None
            upconv = self._add(ConvElu(dec[k + 1] if k < 4 else enc[4], dec[k]))
            self.levels[k] = Level(fuse, deconv, upconv)
        self.final = (self._add(ConvElu(dec[0], dec[0])), self._add(Conv3x3(dec[0], 1)))

    def _add(self, module):
        self.append(module)
        return module

    def fuse(self, k, equi, c2e):
        return self.levels[k].fusion(equi, c2e)

    def forward(self, skips):
        """Depth in (0, MAX_DEPTH) from the five skip features."""
        x = None
        for k in reversed(range(5)):
            level = self.levels[k]
            x = skips[k] if x is None else level.deconv(torch.cat([x, skips[k]], 1))
            x = upsample(level.upconv(x))
        refine, head = self.final
        return MAX_DEPTH * torch.sigmoid(head(refine(x)))


class EquiNet(nn.Module):
    """The equirect baseline: encoder and decoder; forward(equi, cube) ignores `cube`.
    Returns (depth, {"equi_feat4"})."""

    def __init__(self, backbone):
        super().__init__()
        self.equi_encoder = encoder(backbone)
        self.equi_decoder = Decoder(ENCODER_CHANNELS[backbone])

    def forward(self, equi, cube):
        feats = skip_features(self.equi_encoder, equi)
        return self.equi_decoder(feats), {"equi_feat4": feats[4]}


class UniFuseNet(nn.Module):
    """UniFuse for h × 2h inputs: equirect and cube-face encoders; at each level k the cube
    feature goes through C2E and is fused into the equirect one, which then replaces it as the
    decoder's skip. forward(equi [B,3,h,2h], cube strip [B,3,h/2,3h]) returns (depth, aux)."""

    def __init__(self, backbone, height, fusion, squeeze_excite):
        super().__init__()
        enc = ENCODER_CHANNELS[backbone]
        self.equi_encoder = encoder(backbone)
        self.cube_encoder = encoder(backbone)
        self.equi_decoder = Decoder(enc, fusion, squeeze_excite)
        # level k: faces of h/2 / 2^(k+1) pixels, projected to the size of equirect feature k
        self.c2e = [CubeToErp(height >> (k + 2)) for k in range(5)]

    def forward(self, equi, cube):
        batch = equi.shape[0]
        equi_feats = skip_features(self.equi_encoder, equi)
        cube_feats = skip_features(self.cube_encoder, strip_to_faces(cube))
        c2e = [proj(faces_to_strip(f, batch)) for proj, f in zip(self.c2e, cube_feats)]
        fused = [self.equi_decoder.fuse(k, e, c) for k, (e, c) in enumerate(zip(equi_feats, c2e))]
        aux = {"equi_feat4": equi_feats[4], "cube_feat4": cube_feats[4],
               "c2e_feat4": c2e[4], "fused4": fused[4]}
        return self.equi_decoder(fused), aux


def trainable_params(model):
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


# --------------------------------------------------------------------------------------
# Deterministic weight formula for the whole-network fixtures (README "Weight formula")
# --------------------------------------------------------------------------------------

FORMULA_FREQ = 0.37
CONV_GAIN = 2.0
VAR_OFFSET, VAR_SCALE = 1.0, 0.5
GAMMA_SCALE = 0.1
OTHER_SCALE = 0.1


def key_hash(key):
    return sum(key.encode("utf-8"))


def formula_value(key, shape):
    """float32 numpy array for state-dict tensor `key` of `shape` (see README)."""
    n = int(np.prod(shape)) if len(shape) > 0 else 1
    j = np.arange(n, dtype=np.float64)
    base = np.sin(FORMULA_FREQ * j + float(key_hash(key)))
    if len(shape) >= 2:
        fan_in = n / shape[0]
        val = base * CONV_GAIN / math.sqrt(fan_in)
    elif key.endswith("running_var"):
        val = VAR_OFFSET + VAR_SCALE * np.abs(base)
    elif len(shape) == 1 and key.endswith(".weight"):
        val = 1.0 + GAMMA_SCALE * base
    else:
        val = OTHER_SCALE * base
    return val.astype(np.float32).reshape(shape)


def apply_formula(model):
    """Set every state-dict tensor by the formula; return [[key, shape], ...] in state-dict order."""
    keys = []
    with torch.no_grad():
        for k, v in model.state_dict().items():
            if k.endswith("num_batches_tracked"):
                continue
            v.copy_(torch.from_numpy(formula_value(k, list(v.shape))))
            keys.append([k, list(v.shape)])
    return keys


def write_keys_json(folder, keys):
    path = os.path.join(folder, "keys.json")
    with open(path, "w") as f:
        f.write("[\n")
        f.write(",\n".join(json.dumps(k) for k in keys))
        f.write("\n]\n")
    print(f"wrote {os.path.relpath(path, GOLDEN_DIR)} ({len(keys)} keys)")


def export_network(export_py, model, seed):
    """Whole-network case: formula weights, seeded inputs at 64x128, eval mode, float64 run."""
    folder = case_dir(export_py)
    case = os.path.basename(folder)
    keys = apply_formula(model)
    gen = torch.Generator().manual_seed(seed)
    equi = torch.randn(1, 3, 64, 128, generator=gen)
    cube = torch.randn(1, 3, 32, 192, generator=gen)
    model = model.eval().double()
    with torch.no_grad():
        depth, aux = model(equi.double(), cube.double())
    d = depth.float()
    std, lo, hi = d.std().item(), d.min().item(), d.max().item()
    print(f"{case}: depth mean {d.mean().item():.4f} std {std:.4f} min {lo:.4f} max {hi:.4f}")
    assert std > 0.05, "depth output saturated / constant"
    near_limits = ((d < 0.1) | (d > 9.9)).float().mean().item()
    print(f"{case}: fraction of pixels within 0.1 m of 0 or 10: {near_limits:.4f}")
    assert near_limits < 0.05, "depth output saturated at the sigmoid limits"
    t = {"input.equi": equi, "input.cube": cube, "output.depth": d}
    for k, v in aux.items():
        t["output." + k] = v
    write_keys_json(folder, keys)
    save_fixture(folder, t, {"case": case, "params_set_by_formula": sum(int(np.prod(s)) for _, s in keys)})

"""Reference PyTorch modules and helpers for the golden fixtures.

Written from /work/shared/spec/unifuse.md (sections 1 and 2) using only torch /
torchvision primitives; no code of the original UniFuse repository is used.

Every case folder's export.py imports this file. Run them with the torch venv:
    /root/venv-torch/bin/python tests/golden/<case>/export.py
or all at once:
    /root/venv-torch/bin/python tests/golden/export_all.py
"""

import json
import math
import os
import sys

sys.dont_write_bytecode = True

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
# Saving helpers
# --------------------------------------------------------------------------------------


def state_dict_tensors(module, prefix="weights."):
    """State dict of `module` as float32 tensors under `prefix`, num_batches_tracked skipped."""
    out = {}
    for k, v in module.state_dict().items():
        if k.endswith("num_batches_tracked"):
            continue
        out[prefix + k] = v.detach().to(torch.float32).contiguous().clone()
    return out


def save_fixture(case_dir, tensors, meta=None):
    """Write `fixture.safetensors` (all float32, contiguous) into case_dir."""
    clean = {}
    for k, v in tensors.items():
        clean[k] = v.detach().to(torch.float32).contiguous().clone()
    info = {"torch": torch.__version__.split("+")[0], "generator": "export.py"}
    if meta:
        info.update({k: str(v) for k, v in meta.items()})
    # one metadata entry: safetensors writes a multi-entry metadata map in random order,
    # which would make the file bytes differ between runs.
    metadata = {"info": json.dumps(info, sort_keys=True)}
    path = os.path.join(case_dir, "fixture.safetensors")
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


def randomize_params(module, gen, scale=1.0):
    """Overwrite every conv/linear weight & bias with seeded normals scaled by 1/sqrt(fan_in)."""
    with torch.no_grad():
        for name, p in module.named_parameters():
            if p.dim() >= 2:
                fan_in = p[0].numel()
                p.copy_(scale * torch.randn(p.shape, generator=gen) * math.sqrt(2.0 / fan_in))
            elif p.dim() == 1 and not _is_bn_param(module, name):
                p.copy_(0.1 * torch.randn(p.shape, generator=gen))


def _is_bn_param(module, name):
    mod_name = name.rsplit(".", 1)[0]
    m = dict(module.named_modules())[mod_name]
    return isinstance(m, nn.BatchNorm2d)


def run_double(module, *inputs):
    """Run an eval-mode module in float64 on float32 inputs; return float32 outputs."""
    module = module.eval().double()
    with torch.no_grad():
        out = module(*[x.double() for x in inputs])
    if isinstance(out, (tuple, list)):
        return [o.float() for o in out]
    return out.float()


# --------------------------------------------------------------------------------------
# Common layers (spec 1.1)
# --------------------------------------------------------------------------------------


class Conv3x3(nn.Module):
    """ZeroPad2d(1) + Conv2d(k=3, stride 1, pad 0). Keys: conv.weight / conv.bias."""

    def __init__(self, cin, cout, bias=True):
        super().__init__()
        self.pad = nn.ZeroPad2d(1)
        self.conv = nn.Conv2d(cin, cout, 3, bias=bias)

    def forward(self, x):
        return self.conv(self.pad(x))


class ConvBlock(nn.Module):
    """Conv3x3 + ELU. Keys: conv.conv.weight / conv.conv.bias."""

    def __init__(self, cin, cout):
        super().__init__()
        self.conv = Conv3x3(cin, cout)
        self.nonlin = nn.ELU(inplace=True)

    def forward(self, x):
        return self.nonlin(self.conv(x))


def upsample(x):
    return F.interpolate(x, scale_factor=2, mode="nearest")


# --------------------------------------------------------------------------------------
# Fusion modules (spec 1.5)
# --------------------------------------------------------------------------------------


class SELayer(nn.Module):
    def __init__(self, channel, reduction=16):
        super().__init__()
        self.avg_pool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Sequential(
            nn.Linear(channel, channel // reduction, bias=False),
            nn.ReLU(inplace=True),
            nn.Linear(channel // reduction, channel, bias=False),
            nn.Sigmoid(),
        )

    def forward(self, x):
        b, c, _, _ = x.shape
        y = self.avg_pool(x).view(b, c)
        y = self.fc(y).view(b, c, 1, 1)
        return x * y


class CEELayer(nn.Module):
    def __init__(self, channels, SE=True):
        super().__init__()
        c = channels
        self.res_conv1 = nn.Conv2d(2 * c, c, kernel_size=1, padding=0, bias=False)
        self.res_bn1 = nn.BatchNorm2d(c)
        self.res_conv2 = nn.Conv2d(c, c, kernel_size=3, padding=1, bias=False)
        self.res_bn2 = nn.BatchNorm2d(c)
        self.relu = nn.ReLU(inplace=True)
        self.SE = SE
        if SE:
            self.selayer = SELayer(2 * c)
        self.conv = nn.Conv2d(2 * c, c, 1, padding=0, bias=False)

    def forward(self, equi, c2e):
        x = torch.cat([equi, c2e], 1)
        x = self.relu(self.res_bn1(self.res_conv1(x)))
        sc = self.res_bn2(self.res_conv2(x))
        x = c2e + sc
        x = torch.cat([equi, x], 1)
        if self.SE:
            x = self.selayer(x)
        return self.relu(self.conv(x))


class Concat(nn.Module):
    def __init__(self, channels, **kwargs):
        super().__init__()
        self.conv = nn.Conv2d(2 * channels, channels, 1, padding=0, bias=False)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, equi, c2e):
        return self.relu(self.conv(torch.cat([equi, c2e], 1)))


class BiProj(nn.Module):
    def __init__(self, channels, **kwargs):
        super().__init__()
        c = channels
        self.conv_c2e = nn.Sequential(nn.Conv2d(c, c, 3, padding=1), nn.ReLU(inplace=True))
        self.conv_e2c = nn.Sequential(nn.Conv2d(c, c, 3, padding=1), nn.ReLU(inplace=True))
        self.conv_mask = nn.Sequential(nn.Conv2d(2 * c, 1, 1, padding=0), nn.Sigmoid())

    def forward(self, equi, c2e):
        e = self.conv_e2c(equi)
        c = self.conv_c2e(c2e)
        m = self.conv_mask(torch.cat([e, c], 1))
        return equi + c * m


def make_fusion(kind, channels, se):
    if kind == "cee":
        return CEELayer(channels, SE=se)
    if kind == "cat":
        return Concat(channels)
    if kind == "biproj":
        return BiProj(channels)
    raise ValueError(kind)


# --------------------------------------------------------------------------------------
# Cube2Equirec (spec 2.2), the reference's own method: face map + uv + 5-D grid_sample
# --------------------------------------------------------------------------------------


def equirect_facetype(h, w):
    """Face id per equirect pixel (0..5 = F R B L U D), py360convert's method (spec 2.2 step 1)."""
    tp = np.roll(np.arange(4).repeat(w // 4)[None, :].repeat(h, 0), 3 * w // 8, 1)
    mask = np.zeros((h, w // 4), bool)
    t = np.linspace(-np.pi, np.pi, w // 4) / 4
    j = h // 2 - np.round(np.arctan(np.cos(t)) * h / np.pi).astype(int)
    for col, jj in enumerate(j):
        mask[:jj, col] = True
    mask = np.roll(np.concatenate([mask] * 4, 1), 3 * w // 8, 1)
    tp[mask] = 4
    tp[np.flip(mask, 0)] = 5
    return tp.astype(np.int64)


def c2e_grid(face_w, equ_h, equ_w):
    """Returns (tp [h,w] int, grid [1,1,h,w,3] float64) as in spec 2.2 steps 1-3."""
    h, w = equ_h, equ_w
    tp = equirect_facetype(h, w)
    jj = np.arange(w, dtype=np.float64)
    ii = np.arange(h, dtype=np.float64)
    lon = ((jj + 0.5) / w - 0.5) * 2 * np.pi
    lat = -((ii + 0.5) / h - 0.5) * np.pi
    lon, lat = np.meshgrid(lon, lat)  # [h, w]
    u = np.zeros((h, w))
    v = np.zeros((h, w))
    for k in range(4):
        m = tp == k
        u[m] = 0.5 * np.tan(lon[m] - np.pi * k / 2)
        v[m] = -0.5 * np.tan(lat[m]) / np.cos(lon[m] - np.pi * k / 2)
    m = tp == 4
    c = 0.5 * np.tan(np.pi / 2 - lat[m])
    u[m] = c * np.sin(lon[m])
    v[m] = c * np.cos(lon[m])
    m = tp == 5
    c = 0.5 * np.tan(np.pi / 2 - np.abs(lat[m]))
    u[m] = c * np.sin(lon[m])
    v[m] = -c * np.cos(lon[m])
    u = np.clip(u, -0.5, 0.5) * 2
    v = np.clip(v, -0.5, 0.5) * 2
    z = tp / 2.5 - 1
    grid = np.stack([u, v, z], -1)[None, None]  # [1,1,h,w,3]
    return tp, grid


class Cube2Equirec(nn.Module):
    def __init__(self, face_w, equ_h, equ_w):
        super().__init__()
        self.face_w, self.equ_h, self.equ_w = face_w, equ_h, equ_w
        _, grid = c2e_grid(face_w, equ_h, equ_w)
        # Not part of the state dict here (the reference saves it as
        # projectors.{i}.sample_grid; loaders skip it and regenerate).
        self.register_buffer("sample_grid", torch.from_numpy(grid), persistent=False)  # float64

    def forward(self, cube_strip):
        b, c, fw, w6 = cube_strip.shape
        assert fw == self.face_w and w6 == 6 * fw, cube_strip.shape
        # [B, C, fw, 6fw] -> [B, C, 6, fw, fw] (depth axis = face index)
        cube5 = torch.stack(torch.split(cube_strip, fw, dim=-1), dim=2)
        grid = self.sample_grid.to(cube5.dtype).expand(b, -1, -1, -1, -1)
        out = F.grid_sample(cube5, grid, mode="bilinear", padding_mode="border", align_corners=True)
        return out.squeeze(2)


# --------------------------------------------------------------------------------------
# Encoders (spec 1.2)
# --------------------------------------------------------------------------------------


def make_encoder(num_layers):
    """torchvision ResNet / MobileNetV2 without head (weights=None); returns (module, num_ch_enc)."""
    if num_layers == 2:
        m = torchvision.models.mobilenet_v2(weights=None)
        m.features = m.features[:18]  # drop features.18 (1x1 conv to 1280)
        del m.classifier
        return m, [16, 24, 32, 96, 320]
    ctor = {18: torchvision.models.resnet18, 34: torchvision.models.resnet34,
            50: torchvision.models.resnet50, 101: torchvision.models.resnet101}[num_layers]
    m = ctor(weights=None)
    del m.fc
    del m.avgpool
    ch = [64, 64, 128, 256, 512]
    if num_layers > 34:
        ch = [64, 256, 512, 1024, 2048]
    return m, ch


def encode(enc, num_layers, x):
    """Five skip features (spec 1.2 tables)."""
    if num_layers == 2:
        f = enc.features
        f0 = f[1](f[0](x))
        f1 = f[3](f[2](f0))
        f2 = f[6](f[5](f[4](f1)))
        f3 = f2
        for i in range(7, 14):
            f3 = f[i](f3)
        f4 = f3
        for i in range(14, 18):
            f4 = f[i](f4)
        return [f0, f1, f2, f3, f4]
    f0 = enc.relu(enc.bn1(enc.conv1(x)))
    f1 = enc.layer1(enc.maxpool(f0))
    f2 = enc.layer2(f1)
    f3 = enc.layer3(f2)
    f4 = enc.layer4(f3)
    return [f0, f1, f2, f3, f4]


NUM_CH_DEC = [16, 32, 64, 128, 256]


# --------------------------------------------------------------------------------------
# Whole networks (spec 1.3 / 1.4)
# --------------------------------------------------------------------------------------


class Equi(nn.Module):
    def __init__(self, num_layers, equi_h, equi_w, max_depth=10.0, **kwargs):
        super().__init__()
        self.num_layers = num_layers
        self.equi_encoder, ce = make_encoder(num_layers)
        cd = NUM_CH_DEC
        mods = [
            ConvBlock(ce[4], cd[4]),          # 0 upconv_5
            ConvBlock(cd[4] + ce[3], cd[4]),  # 1 deconv_4
            ConvBlock(cd[4], cd[3]),          # 2 upconv_4
            ConvBlock(cd[3] + ce[2], cd[3]),  # 3 deconv_3
            ConvBlock(cd[3], cd[2]),          # 4 upconv_3
            ConvBlock(cd[2] + ce[1], cd[2]),  # 5 deconv_2
            ConvBlock(cd[2], cd[1]),          # 6 upconv_2
            ConvBlock(cd[1] + ce[0], cd[1]),  # 7 deconv_1
            ConvBlock(cd[1], cd[0]),          # 8 upconv_1
            ConvBlock(cd[0], cd[0]),          # 9 deconv_0
            Conv3x3(cd[0], 1),                # 10 depthconv_0
        ]
        self.equi_decoder = nn.ModuleList(mods)
        self.max_depth = max_depth  # the reference's 0-dim Parameter (10.0); not set by the formula

    def forward(self, equi, cube=None):
        d = self.equi_decoder
        f0, f1, f2, f3, f4 = encode(self.equi_encoder, self.num_layers, equi)
        x = upsample(d[0](f4))
        x = upsample(d[2](d[1](torch.cat([x, f3], 1))))
        x = upsample(d[4](d[3](torch.cat([x, f2], 1))))
        x = upsample(d[6](d[5](torch.cat([x, f1], 1))))
        x = upsample(d[8](d[7](torch.cat([x, f0], 1))))
        x = d[9](x)
        return self.max_depth * torch.sigmoid(d[10](x)), {"equi_feat4": f4}


class UniFuse(nn.Module):
    def __init__(self, num_layers, equi_h, equi_w, max_depth=10.0, fusion_type="cee", se_in_fusion=True):
        super().__init__()
        self.num_layers = num_layers
        self.equi_encoder, ce = make_encoder(num_layers)
        self.cube_encoder, _ = make_encoder(num_layers)
        cd = NUM_CH_DEC
        fu = lambda c: make_fusion(fusion_type, c, se_in_fusion)  # noqa: E731
        mods = [
            fu(ce[4]),                        # 0 fusion_5
            ConvBlock(ce[4], cd[4]),          # 1 upconv_5
            fu(ce[3]),                        # 2 fusion_4
            ConvBlock(cd[4] + ce[3], cd[4]),  # 3 deconv_4
            ConvBlock(cd[4], cd[3]),          # 4 upconv_4
            fu(ce[2]),                        # 5 fusion_3
            ConvBlock(cd[3] + ce[2], cd[3]),  # 6 deconv_3
            ConvBlock(cd[3], cd[2]),          # 7 upconv_3
            fu(ce[1]),                        # 8 fusion_2
            ConvBlock(cd[2] + ce[1], cd[2]),  # 9 deconv_2
            ConvBlock(cd[2], cd[1]),          # 10 upconv_2
            fu(ce[0]),                        # 11 fusion_1
            ConvBlock(cd[1] + ce[0], cd[1]),  # 12 deconv_1
            ConvBlock(cd[1], cd[0]),          # 13 upconv_1
            ConvBlock(cd[0], cd[0]),          # 14 deconv_0
            Conv3x3(cd[0], 1),                # 15 depthconv_0
        ]
        self.equi_decoder = nn.ModuleList(mods)
        H, W = equi_h, equi_w
        # levels 5,4,3,2,1
        self.projectors = nn.ModuleList([
            Cube2Equirec(H // 64, H // 32, W // 32),
            Cube2Equirec(H // 32, H // 16, W // 16),
            Cube2Equirec(H // 16, H // 8, W // 8),
            Cube2Equirec(H // 8, H // 4, W // 4),
            Cube2Equirec(H // 4, H // 2, W // 2),
        ])
        self.max_depth = max_depth

    def forward(self, equi, cube):
        d = self.equi_decoder
        B = equi.shape[0]
        fw = cube.shape[2]
        faces = torch.cat(torch.split(cube, fw, dim=-1), dim=0)  # [6B, 3, fw, fw], face*B + b
        fe = encode(self.equi_encoder, self.num_layers, equi)
        fc = encode(self.cube_encoder, self.num_layers, faces)
        # per level: [6B,C,h,h] -> strip [B,C,h,6h] -> C2E [B,C,2h,4h]
        c2e = []
        for lvl in range(5):
            strip = torch.cat(torch.split(fc[lvl], B, dim=0), dim=-1)
            c2e.append(self.projectors[4 - lvl](strip))
        f4 = d[0](fe[4], c2e[4])
        x = upsample(d[1](f4))
        f3 = d[2](fe[3], c2e[3])
        x = upsample(d[4](d[3](torch.cat([x, f3], 1))))
        f2 = d[5](fe[2], c2e[2])
        x = upsample(d[7](d[6](torch.cat([x, f2], 1))))
        f1 = d[8](fe[1], c2e[1])
        x = upsample(d[10](d[9](torch.cat([x, f1], 1))))
        f0 = d[11](fe[0], c2e[0])
        x = upsample(d[13](d[12](torch.cat([x, f0], 1))))
        x = d[14](x)
        pred = self.max_depth * torch.sigmoid(d[15](x))
        aux = {"equi_feat4": fe[4], "cube_feat4": fc[4], "c2e_feat4": c2e[4], "fused4": f4}
        return pred, aux


# --------------------------------------------------------------------------------------
# Deterministic weight formula for the whole-network fixtures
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


def formula_skip(key):
    return key.endswith("num_batches_tracked") or key == "max_depth" or key.endswith("sample_grid")


def apply_formula(model):
    """Set every state-dict tensor by the formula; return [[key, shape], ...] in state-dict order."""
    sd = model.state_dict()
    keys = []
    with torch.no_grad():
        for k, v in sd.items():
            if formula_skip(k):
                continue
            v.copy_(torch.from_numpy(formula_value(k, list(v.shape))))
            keys.append([k, list(v.shape)])
    return keys


def write_keys_json(case_dir, keys):
    path = os.path.join(case_dir, "keys.json")
    with open(path, "w") as f:
        f.write("[\n")
        f.write(",\n".join(json.dumps(k) for k in keys))
        f.write("\n]\n")
    print(f"wrote {os.path.relpath(path, GOLDEN_DIR)} ({len(keys)} keys)")


def count_trainable(model):
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def export_network(case_dir, model, seed, case):
    """Whole-network fixture: formula weights, seeded inputs at 64x128, eval mode, float64 run."""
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
    write_keys_json(case_dir, keys)
    save_fixture(case_dir, t, {"case": case, "params_set_by_formula": sum(int(np.prod(s)) for _, s in keys)})

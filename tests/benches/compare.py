"""PyTorch side of `cargo xtask bench compare`: the twin of `compare.rs`, with the same interface.

    python compare.py ROW    time one row; print one JSON line
    python compare.py ops    print the per-op rows of UniFuse R18 at 1x3x512x1024 as a JSON list
    python compare.py ops:BxH    the same at batch B and height H (e.g. ops:2x256, a training row)

The networks are the project's own PyTorch definition, `tests/golden/pano_ref.py` (never the
reference repository's code). The thread count is `OMP_NUM_THREADS` (set by xtask for both
sides, next to `RAYON_NUM_THREADS` for pano). Row names, timings and the JSON line are those of
`compare.rs`; see its header. `PANO_BENCH_DEVICE=cuda` runs the network rows on the GPU (the
`gpu-check` script), synchronising after each run and adding the peak GPU memory that
PyTorch's allocator held (`peak_cuda_mib`).
"""

import json
import os
import statistics
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "golden"))
import pano_ref  # noqa: E402  (after the path; it sets one thread and determinism: undone below)

RUNS = 3
DEVICE = torch.device(os.environ.get("PANO_BENCH_DEVICE", "cpu"))


def sync():
    if DEVICE.type == "cuda":
        torch.cuda.synchronize()
BERHU_THRESHOLD = 0.2
LR, BETAS, EPS = 1e-4, (0.9, 0.999), 1e-8  # pano_train::optim::OptimConfig::default()


def median_secs(f):
    """Run `f` once to warm up, then RUNS times; the median in seconds."""
    f()
    sync()
    times = []
    for _ in range(RUNS):
        start = time.perf_counter()
        f()
        sync()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def peak_rss_mib():
    """Peak resident memory of this process (Linux VmHWM), in MiB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return None


def ints(text):
    return [int(v) for v in text.split(",")]


def network(name, height):
    if name == "unifuse":
        return pano_ref.UniFuseNet("resnet18", height, "cee", True).to(DEVICE)
    if name == "equi":
        return pano_ref.EquiNet("resnet18").to(DEVICE)
    raise ValueError(f"unknown network {name!r}")


def random_inputs(batch, height):
    """Normal ERP input [b, 3, h, 2h] and cube strip [b, 3, h/2, 3h], as compare.rs draws them."""
    equi = torch.randn(batch, 3, height, 2 * height, device=DEVICE)
    cube = torch.randn(batch, 3, height // 2, 3 * height, device=DEVICE)
    return equi, cube


def berhu(pred, gt, mask):
    """BerHu over the valid pixels (gt > 0 and mask set), written from the formula of
    `pano_train::loss::berhu`: d = |gt − pred|, δ = 0.2·max d (read to the host), d where d < δ,
    (d² + δ²)/(2δ) where d > δ, 0 where d == δ; the mean over valid pixels."""
    valid = (gt > 0) & (mask > 0.5)
    d = (gt - pred).abs()[valid]
    delta = BERHU_THRESHOLD * d.max().item()
    cost = torch.where(d > delta, (d * d + delta * delta) / (2 * delta), d)
    return torch.where(d == delta, torch.zeros_like(cost), cost).mean()


def forward_row(name, batch, height):
    net = network(name, height).eval()
    equi, cube = random_inputs(batch, height)

    def run():
        with torch.no_grad():
            net(equi, cube)

    return {"run": median_secs(run)}


def train_row(name, batch, height):
    net = network(name, height).train()
    optim = torch.optim.Adam(net.parameters(), lr=LR, betas=BETAS, eps=EPS)
    equi, cube = random_inputs(batch, height)
    gt = torch.empty(batch, 1, height, 2 * height, device=DEVICE).uniform_(0.5, 8.0)
    mask = torch.ones_like(gt)

    def step():
        optim.zero_grad(set_to_none=True)
        depth, _ = net(equi, cube)
        berhu(depth, gt, mask).backward()
        optim.step()

    return {"run": median_secs(step)}


def conv_row(shape, conv):
    """Forward, input gradient and weight gradient of one convolution, timed separately."""
    n, c, h, w = shape
    out, k, stride, pad, bias = conv
    x = torch.randn(n, c, h, w)
    weight = torch.randn(out, c, k, k)
    b = torch.randn(out) if bias else None
    with torch.no_grad():
        grad = torch.ones_like(F.conv2d(x, weight, b, stride, pad))

    def forward():
        with torch.no_grad():
            F.conv2d(x, weight, b, stride, pad)

    def backward(mask):
        torch.ops.aten.convolution_backward(
            grad, x, weight, None, [stride] * 2, [pad] * 2, [1, 1], False, [0, 0], 1, mask
        )

    return {
        "fwd": median_secs(forward),
        "dx": median_secs(lambda: backward([True, False, False])),
        "dw": median_secs(lambda: backward([False, True, False])),
    }


def fwd_bwd_row(op, x):
    """Forward and backward of `op` on `x`: the gradients of x and, for a module, of its
    parameters."""
    x.requires_grad_(True)
    grad = torch.ones_like(x)

    def run():
        x.grad = None
        if isinstance(op, nn.Module):
            op.zero_grad(set_to_none=True)
        op(x).backward(grad)

    return {"run": median_secs(run)}


def run_row(row):
    kind, *args = row.split(":")
    if kind in ("forward", "train"):
        name, size = args
        batch, height = (int(v) for v in size.split("x"))
        return (forward_row if kind == "forward" else train_row)(name, batch, height)
    if kind == "conv":
        return conv_row(ints(args[0]), ints(args[1]))
    if kind == "bn":
        shape = ints(args[0])
        return fwd_bwd_row(nn.BatchNorm2d(shape[1]).train(), torch.randn(*shape))
    if kind == "elu":
        return fwd_bwd_row(F.elu, torch.randn(*ints(args[0])))
    raise ValueError(f"unknown row {row!r}")


def ops_rows(batch, height):
    """Every distinct convolution of UniFuse R18 CEE+SE at batch x 3 x height x 2·height as it
    occurs (batch in the ERP branch, 6·batch in the cube branch), in order of first use, with
    where it is first used and how often; then BatchNorm and ELU at their largest input."""
    net = network("unifuse", height).eval()
    # pano_ref's Conv3x3 pads with F.pad and then convolves with padding 0; pano's convolves
    # with padding 1: record those as a padding-1 convolution of the unpadded input.
    prepadded = {id(m.conv) for m in net.modules() if isinstance(m, pano_ref.Conv3x3)}
    convs, largest = {}, {}

    def on_conv(name):
        def hook(m, inputs):
            n, c, h, w = inputs[0].shape
            pad = m.padding[0]
            if id(m) in prepadded:
                h, w, pad = h - 2, w - 2, 1
            bias = int(m.bias is not None)
            key = f"conv:{n},{c},{h},{w}:{m.out_channels},{m.kernel_size[0]},{m.stride[0]},{pad},{bias}"
            entry = convs.setdefault(key, {"row": key, "where": name, "uses": 0})
            entry["uses"] += 1

        return hook

    def on_largest(kind, name):
        def hook(m, inputs, output):
            x = inputs[0] if kind == "bn" else output
            if kind not in largest or x.numel() > largest[kind][1].numel():
                largest[kind] = (name, x)

        return hook

    for name, m in net.named_modules():
        if isinstance(m, nn.Conv2d):
            m.register_forward_pre_hook(on_conv(name))
        elif isinstance(m, nn.BatchNorm2d):
            m.register_forward_hook(on_largest("bn", name))
        elif isinstance(m, pano_ref.ConvElu):
            m.register_forward_hook(on_largest("elu", name))  # the ELU's input = its output's shape
    with torch.no_grad():
        net(*random_inputs(batch, height))
    rows = list(convs.values())
    for kind in ("bn", "elu"):
        name, x = largest[kind]
        rows.append({"row": f"{kind}:" + ",".join(str(v) for v in x.shape), "where": name, "uses": 1})
    return rows


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    threads = int(os.environ.get("OMP_NUM_THREADS", "2"))
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(False)
    torch.backends.cudnn.benchmark = True  # PyTorch's own autotuning, as Burn's autotune on GPUs
    if sys.argv[1] == "ops" or sys.argv[1].startswith("ops:"):
        batch, height = (int(v) for v in (sys.argv[1][4:] or "1x512").split("x"))
        print(json.dumps(ops_rows(batch, height)))
        return
    row = sys.argv[1]
    secs = run_row(row)
    cuda = DEVICE.type == "cuda"
    print(json.dumps({
        "row": row,
        "secs": secs,
        "peak_rss_mib": peak_rss_mib(),
        "peak_cuda_mib": torch.cuda.max_memory_allocated() / 2**20 if cuda else None,
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }))


if __name__ == "__main__":
    main()

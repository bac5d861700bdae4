"""The GPU check: run on a machine with an NVIDIA GPU, from the folder `cargo xtask gpu-check`
prepared (no Rust, no network needed; Python 3 with PyTorch for the PyTorch rows).

    python3 gpu_check.py            # everything, within about 9.5 minutes
    python3 gpu_check.py --budget S # another time budget in seconds

1. The parity suite (`crates/cli/tests/gpu.rs`, the same tests as `cargo xtask test-wgpu`) on
   each GPU backend, cuda then wgpu: every `parity ...` figure and the test results.
2. Timings of UniFuse R18 CEE+SE: forward at 1×3×512×1024, training steps at batch 6 at
   512×1024 and batch 8 at 256×512 (median of 5 after a warm-up; samples/s), on pano-cuda
   (the suite's ignored test `timing`), pano-wgpu and PyTorch CUDA (`benches/compare.py`, the project's PyTorch network
   `golden/pano_ref.py`), side by side in this run. Peak GPU memory is the largest
   `nvidia-smi` reading for the row's process (the same measure on every side), polled every
   0.2 s.

It prints a markdown report and writes it with the raw outputs to `report/` next to this file.
A section that would not finish within the budget is skipped and named as skipped.
"""

import json
import lzma
import os
import stat
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
BIN = os.path.join(HERE, "bin")
REPORT = os.path.join(HERE, "report")
ROWS = [
    ("forward:unifuse:1x512", "forward, 1×3×512×1024"),
    ("train:unifuse:6x512", "training step, batch 6 at 512×1024"),
    ("train:unifuse:8x256", "training step, batch 8 at 256×512"),
]


def unpack():
    """Decompress `bin/*.xz` (once) and make the programs executable."""
    for name in sorted(os.listdir(BIN)):
        if not name.endswith(".xz"):
            continue
        out = os.path.join(BIN, name[:-3])
        if not os.path.exists(out):
            with lzma.open(os.path.join(BIN, name)) as src, open(out + ".tmp", "wb") as dst:
                dst.write(src.read())
            os.rename(out + ".tmp", out)
        os.chmod(out, os.stat(out).st_mode | stat.S_IXUSR)


def gpu_memory_mib(pid):
    """The GPU memory `nvidia-smi` reports for process `pid`, MiB (None if it cannot tell)."""
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-compute-apps=pid,used_memory", "--format=csv,noheader,nounits"],
            capture_output=True, text=True, timeout=5,
        ).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None
    for line in out.splitlines():
        parts = [p.strip() for p in line.split(",")]
        if len(parts) == 2 and parts[0] == str(pid) and parts[1].isdigit():
            return int(parts[1])
    return 0


def run(cmd, env, timeout):
    """Run `cmd`; (exit code or 'timeout', combined output, peak GPU MiB, seconds)."""
    start = time.time()
    log = open(os.path.join(REPORT, "current.log"), "w+")
    proc = subprocess.Popen(cmd, env={**os.environ, **env}, stdout=log, stderr=subprocess.STDOUT)
    peak = None
    while proc.poll() is None:
        if time.time() - start > timeout:
            proc.kill()
            proc.wait()
            break
        mib = gpu_memory_mib(proc.pid)
        if mib is not None:
            peak = max(peak or 0, mib)
        time.sleep(0.2)
    log.seek(0)
    output = log.read()
    log.close()
    code = "timeout" if proc.returncode == -9 and time.time() - start > timeout else proc.returncode
    return code, output, peak, time.time() - start


def main():
    budget = 570.0
    if "--budget" in sys.argv:
        budget = float(sys.argv[sys.argv.index("--budget") + 1])
    deadline = time.time() + budget
    os.makedirs(REPORT, exist_ok=True)
    unpack()
    lines = ["# pano GPU check", ""]
    try:
        gpu = subprocess.run(
            ["nvidia-smi", "--query-gpu=name,memory.total,driver_version", "--format=csv,noheader"],
            capture_output=True, text=True, timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        gpu = "unknown (nvidia-smi failed)"
    lines += [f"GPU: {gpu}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}", ""]
    env = {"PANO_BIN": os.path.join(BIN, "pano"), "RUST_BACKTRACE": "1"}

    lines += ["## Parity (GPU vs flex, relative to each tensor's scale)", ""]
    for backend in ("cuda", "wgpu"):
        left = deadline - time.time()
        if left < 120:
            lines.append(f"- {backend}: skipped ({left:.0f} s of the budget left)")
            continue
        code, out, _, secs = run(
            [os.path.join(BIN, "gpu-tests"), "--nocapture", "--test-threads", "1"],
            # (the ignored `timing` test is not run here)
            {**env, "PANO_GPU_BACKEND": backend}, min(left - 60, 240),
        )
        with open(os.path.join(REPORT, f"parity-{backend}.log"), "w") as f:
            f.write(out)
        lines.append(f"- {backend}: exit {code} in {secs:.0f} s")
        lines += [f"  - {l.strip()}" for l in out.splitlines()
                  if l.startswith("parity ") or l.startswith("test result") or "FAILED" in l]

    lines += ["", "## Timings (median of 5 after a warm-up)", "",
              "| row | side | time | samples/s | peak GPU MiB |", "|---|---|---|---|---|"]
    tests = os.path.join(BIN, "gpu-tests")
    timing = [tests, "--ignored", "--exact", "timing", "--nocapture"]
    sides = [
        ("pano cuda", lambda row: timing, lambda row: {"PANO_GPU_BACKEND": "cuda", "PANO_BENCH_ROW": row}),
        ("PyTorch CUDA", lambda row: [sys.executable, os.path.join(HERE, "benches", "compare.py"), row],
         lambda row: {"PANO_BENCH_DEVICE": "cuda", "OMP_NUM_THREADS": str(os.cpu_count() or 1)}),
        ("pano wgpu", lambda row: timing, lambda row: {"PANO_GPU_BACKEND": "wgpu", "PANO_BENCH_ROW": row}),
    ]
    raw = []
    for row, label in ROWS:
        batch = int(row.split(":")[2].split("x")[0])
        for side, cmd, side_env in sides:
            left = deadline - time.time()
            if left < 30:
                lines.append(f"| {label} | {side} | skipped ({left:.0f} s left) | | |")
                continue
            code, out, peak, _ = run(cmd(row), {**env, **side_env(row)}, min(left - 10, 150))
            found = [l[l.find('{"row"'):] for l in out.splitlines() if '{"row"' in l]
            result = json.loads(found[0]) if found else None
            raw.append({"row": row, "side": side, "code": code, "result": result, "peak_gpu_mib": peak,
                        "output": out[-2000:]})
            if result is None:
                lines.append(f"| {label} | {side} | failed ({code}) | | |")
                continue
            secs = result.get("run", result.get("secs"))
            if isinstance(secs, dict):
                secs = secs["run"]
            lines.append(f"| {label} | {side} | {secs * 1000:.1f} ms | {batch / secs:.2f} | {peak} |")
    with open(os.path.join(REPORT, "timings.json"), "w") as f:
        json.dump(raw, f, indent=1)
    text = "\n".join(lines) + "\n"
    with open(os.path.join(REPORT, "report.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()

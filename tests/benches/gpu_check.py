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
3. The encoder test (`encoder_gradients_match_flex`, ten runs in one process) in several
   processes on each GPU backend, then once more with a cubecl.toml decisions sink: the build
   has Burn's `autotune-checks`, so every autotuned call runs every candidate kernel on the same
   inputs and the report lists the candidates that ran and disagreed with the first (none is
   the expected outcome).

It prints a markdown report and writes it with the raw outputs to `report/` next to this file.
A section that would not finish within the budget is skipped and named as skipped. On a machine
without an NVIDIA GPU every section says so in one line (the cuda line is `pano`'s own driver
check), so the script can be tried anywhere.

CUDA's `libdevice.10.bc` (math functions the cuda kernels link) is taken from the machine's
toolkit (`CUDA_PATH`, `/usr/local/cuda`, ...) when it has one, else from `cuda/` in this folder.
"""

import json
import os
import subprocess
import sys
import tarfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
BIN = os.path.join(HERE, "bin")
REPORT = os.path.join(HERE, "report")
# The build has Burn's `autotune-checks`, which runs every candidate kernel of every autotuned
# call whenever autotune logging is on, and cubecl's default level ("minimal") is on: every
# process runs in a folder whose cubecl.toml turns the logging off, except the checks run.
QUIET = os.path.join(REPORT, "quiet")
ROWS = [
    ("forward:unifuse:1x512", "forward, 1×3×512×1024"),
    ("train:unifuse:6x512", "training step, batch 6 at 512×1024"),
    ("train:unifuse:8x256", "training step, batch 8 at 256×512"),
]


def unpack():
    """Unpack `bin.tar.xz` into `bin/` (once)."""
    if os.path.exists(os.path.join(BIN, "gpu-tests")):
        return
    with tarfile.open(os.path.join(HERE, "bin.tar.xz"), "r:xz") as archive:
        safe = {"filter": "tar"} if hasattr(tarfile, "tar_filter") else {}
        archive.extractall(BIN + ".tmp", **safe)
    os.rename(BIN + ".tmp", BIN)


def cuda_env():
    """`CUDA_PATH` for the kernels' libdevice: the machine's toolkit if it has one, else ours."""
    lib = os.path.join("nvvm", "libdevice", "libdevice.10.bc")
    roots = [os.environ.get("CUDA_PATH"), "/usr/local/cuda", "/opt/cuda", "/usr/lib/cuda", "/usr"]
    if any(r and os.path.isfile(os.path.join(r, lib)) for r in roots):
        return {}
    return {"CUDA_PATH": os.path.join(HERE, "cuda")}


def no_gpu():
    """Why there is no NVIDIA GPU to check, or None when `nvidia-smi` lists one."""
    try:
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"nvidia-smi does not run ({e.__class__.__name__})"
    if out.returncode != 0 or "GPU" not in out.stdout:
        return "nvidia-smi lists no GPU"
    return None


def side_check(side, env):
    """Why `side` cannot run here (one line), or None."""
    if side == "PyTorch CUDA":
        code = "import torch; print(torch.cuda.is_available())"
        try:
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 timeout=120)
        except (OSError, subprocess.TimeoutExpired) as e:
            return f"PyTorch does not start ({e.__class__.__name__})"
        if out.returncode != 0:
            return "no PyTorch (" + (out.stderr.strip().splitlines() or ["?"])[-1] + ")"
        return None if out.stdout.strip() == "True" else "torch.cuda.is_available() is False"
    backend = side.split()[-1]
    out = subprocess.run([os.path.join(BIN, "pano"), "info", "--height", "64", "--measure",
                          "--backend", backend], capture_output=True, text=True,
                         env={**os.environ, **env}, timeout=300, cwd=QUIET)
    if out.returncode != 0:
        return (out.stderr.strip().splitlines() or [f"exit {out.returncode}"])[-1]
    return None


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


def config_folder(path, decisions):
    """`path`, made, holding a cubecl.toml: autotune logging off, and a decisions sink on
    stderr if `decisions` (every autotuned call then checks all its candidates)."""
    os.makedirs(path, exist_ok=True)
    text = '[autotune.logger]\nlevel = "disabled"\n'
    if decisions:
        text += "[autotune.decisions]\nstderr = true\n"
    with open(os.path.join(path, "cubecl.toml"), "w") as f:
        f.write(text)
    return path


def run(cmd, env, timeout, cwd=QUIET):
    """Run `cmd` (in `cwd`); (exit code or 'timeout', combined output, peak GPU MiB, seconds)."""
    start = time.time()
    log = open(os.path.join(REPORT, "current.log"), "w+")
    proc = subprocess.Popen(cmd, env={**os.environ, **env}, stdout=log, stderr=subprocess.STDOUT,
                            cwd=cwd)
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


def disagreements(log):
    """(decisions, checks of candidates that ran, [(operation, candidate) that disagreed]) in the
    autotune decisions a cubecl.toml sink wrote to `log`."""
    decisions = checked = 0
    wrong = []
    for line in log.splitlines():
        line = line.strip()
        if not line.startswith("{") or '"checks"' not in line:
            continue
        try:
            d = json.loads(line)
        except ValueError:
            continue
        if d.get("checks") is None:
            continue
        decisions += 1
        ran = {r["outcome"]["Ok"]["name"] for r in d.get("results", []) if "Ok" in r["outcome"]}
        operation = next(iter(d["key"])) if isinstance(d["key"], dict) else str(d["key"])
        for c in d["checks"]:
            if c["name"] in ran:
                checked += 1
                if not c["passed"]:
                    wrong.append((operation, c["name"]))
    return decisions, checked, wrong


def encoder_repeats(why, env, deadline, processes=4):
    """Section 3: the encoder test in `processes` processes per backend, then with checks."""
    lines = ["", f"## Encoder gradients in {processes} processes, then with autotune checks", ""]
    test = [os.path.join(BIN, "gpu-tests"), "--exact", "encoder_gradients_match_flex",
            "--nocapture", "--test-threads", "1"]
    sink = config_folder(os.path.join(REPORT, "checks"), decisions=True)
    for backend in ("cuda", "wgpu"):
        if why[f"pano {backend}"]:
            lines.append(f"- {backend}: no GPU: {why[f'pano {backend}']}")
            continue
        side = {**env, "PANO_GPU_BACKEND": backend}
        passed, worst = 0, 0.0
        for k in range(processes):
            left = deadline - time.time()
            if left < 40:
                lines.append(f"- {backend}: process {k + 1} skipped ({left:.0f} s left)")
                break
            code, out, _, _ = run(test, side, min(left - 20, 120))
            passed += code == 0
            figures = [float(l.rsplit(":", 1)[1].split()[0]) for l in out.splitlines()
                       if l.startswith("parity encoder parameter gradients")]
            worst = max([worst] + figures)
        lines.append(f"- {backend}: {passed} of {processes} processes passed, worst parameter "
                     f"gradient {worst:.1e}")
        left = deadline - time.time()
        if left < 40:
            lines.append(f"- {backend}: checks skipped ({left:.0f} s left)")
            continue
        code, out, _, _ = run(test, side, min(left - 20, 180), cwd=sink)
        with open(os.path.join(REPORT, f"checks-{backend}.log"), "w") as f:
            f.write(out)
        decisions, checked, wrong = disagreements(out)
        lines.append(f"- {backend} with checks: exit {code}; {decisions} tuned decisions, "
                     f"{checked} checks of candidates that ran, disagreeing: "
                     f"{', '.join(f'{o} {c}' for o, c in wrong) or 'none'}")
    return lines


def main():
    budget = 570.0
    if "--budget" in sys.argv:
        budget = float(sys.argv[sys.argv.index("--budget") + 1])
    deadline = time.time() + budget
    os.makedirs(REPORT, exist_ok=True)
    config_folder(QUIET, decisions=False)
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
    env = {"PANO_BIN": os.path.join(BIN, "pano"), "RUST_BACKTRACE": "1", **cuda_env()}
    lines += [f"libdevice: {env.get('CUDA_PATH', 'the machine toolkit')}", ""]
    missing = no_gpu()
    why = {
        "pano cuda": side_check("pano cuda", env),
        "PyTorch CUDA": side_check("PyTorch CUDA", env),
        "pano wgpu": f"{missing} (wgpu would run on a CPU device)" if missing
        else side_check("pano wgpu", env),
    }

    lines += ["## Parity (GPU vs flex, relative to each tensor's scale)", ""]
    for backend in ("cuda", "wgpu"):
        left = deadline - time.time()
        if why[f"pano {backend}"]:
            lines.append(f"- {backend}: no GPU: {why[f'pano {backend}']}")
            continue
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
            if why[side]:
                lines.append(f"| {label} | {side} | no GPU: {why[side]} | | |")
                continue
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
    lines += encoder_repeats(why, env, deadline)
    text = "\n".join(lines) + "\n"
    with open(os.path.join(REPORT, "report.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()

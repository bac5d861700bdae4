"""Regenerate golden fixtures: every case folder holding an export.py, or the ones named.

    .venv/bin/python tests/golden/export_all.py [case ...]

Each case runs in a process of its own, with this folder on the module path (for pano_ref)
and without writing bytecode.
"""
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
cases = sys.argv[1:] or sorted(
    d for d in os.listdir(HERE) if os.path.isfile(os.path.join(HERE, d, "export.py"))
)
path = os.pathsep.join(p for p in (HERE, os.environ.get("PYTHONPATH")) if p)
env = dict(os.environ, PYTHONPATH=path, PYTHONDONTWRITEBYTECODE="1")
for case in cases:
    script = os.path.join(HERE, case, "export.py")
    if not os.path.isfile(script):
        sys.exit(f"no case {case!r}: {script} does not exist")
    subprocess.run([sys.executable, script], check=True, env=env)

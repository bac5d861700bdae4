"""Regenerate every golden fixture: /root/venv-torch/bin/python tests/golden/export_all.py"""
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
CASES = [
    "basic_block", "bottleneck", "inverted_residual_t6", "inverted_residual_t1",
    "cee_se", "cee_nose", "concat", "biproj", "c2e",
    "equi_r18_tiny", "unifuse_r18_cee_se_tiny", "unifuse_mv2_cat_tiny", "legacy_pth",
]
env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
for case in CASES:
    subprocess.run([sys.executable, os.path.join(HERE, case, "export.py")], check=True, env=env)

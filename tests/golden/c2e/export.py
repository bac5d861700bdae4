"""Golden fixture: the reference's Cube2Equirec (spec 2.2): py360convert face-type map,
uv map, 5-D grid and F.grid_sample(padding_mode="border", align_corners=True) on the
cube strip reshaped to [B, C, 6, fw, fw].

Sub-cases (suffix _fw<N>): face_w N -> equirect 2N x 4N, random normal strips [2,3,N,6N].
fw4 and fw8 are the requested ones; fw1 and fw2 are the two tiny levels the whole
networks hit at 64x128 (levels 5 and 4). Also stored per sub-case: output.face_id_fw<N>
[2N,4N] (0..5 = F R B L U D, as float) and output.grid_fw<N> [2N,4N,3] (u, v, tp/2.5-1).

Sub-case "spec": the 4x24 channel-0 strip of spec section 8 ([1,1,4,24]) -> [1,1,8,16];
rows 0 and 3 equal the spec's printed vectors.
"""
import os
import sys

sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from pano_ref import *  # noqa: E402,F401,F403


gen = torch.Generator().manual_seed(1020)
t = {}
for fw in (1, 2, 4, 8):
    h, w = 2 * fw, 4 * fw
    c2e = Cube2Equirec(fw, h, w)
    cube = torch.randn(2, 3, fw, 6 * fw, generator=gen)
    t[f"input.cube_fw{fw}"] = cube
    t[f"output.equi_fw{fw}"] = run_double(c2e, cube)
    tp, grid = c2e_grid(fw, h, w)
    t[f"output.face_id_fw{fw}"] = torch.from_numpy(tp.astype(np.float32))
    t[f"output.grid_fw{fw}"] = torch.from_numpy(grid[0, 0])

spec_strip = torch.tensor([
    [47, 45, 50, 59, 59, 57, 62, 71, 71, 69, 26, 35, 35, 33, 38, 47, 35, 26, 69, 71, 98, 107, 112, 110],
    [63, 64, 68, 75, 75, 76, 80, 87, 87, 88, 44, 51, 51, 52, 56, 63, 33, 14, 50, 62, 100, 119, 131, 119],
    [82, 89, 93, 94, 94, 101, 105, 106, 106, 113, 69, 70, 70, 77, 81, 82, 38, 26, 38, 57, 95, 107, 143, 124],
    [98, 107, 112, 110, 110, 119, 124, 122, 122, 131, 88, 86, 86, 95, 100, 98, 47, 45, 50, 59, 86, 88, 131, 122],
], dtype=torch.float32)[None, None]
spec_out = run_double(Cube2Equirec(4, 8, 16), spec_strip)
row0 = [30.1942, 27.0347, 25.059, 24.5679, 25.3856, 27.0329, 29.0086, 31.0118,
        32.9882, 34.9914, 36.9671, 38.6144, 39.4321, 38.941, 36.9653, 33.8058]
row3 = [57.7664, 50.6194, 54.6012, 57.7012, 60.0881, 62.6194, 66.6012, 69.7012,
        72.0881, 74.6194, 78.6012, 81.7012, 84.0881, 86.6194, 90.6012, 84.0229]
assert torch.allclose(spec_out[0, 0, 0], torch.tensor(row0), atol=1e-4)
assert torch.allclose(spec_out[0, 0, 3], torch.tensor(row3), atol=1e-4)
t["input.cube_spec"] = spec_strip
t["output.equi_spec"] = spec_out
save_fixture(HERE, t, {"case": "c2e"})

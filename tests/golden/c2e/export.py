"""Golden fixture: C2E as the reference does it (UniFuse `networks/layers.py::Cube2Equirec`): py360convert face-id map, face
coordinates, 5-D grid and F.grid_sample(padding_mode="border", align_corners=True) on the cube
strip read as [B, C, 6, fw, fw].

Sub-cases (suffix _fw<N>): face_w N -> equirect 2N x 4N, random normal strips [2,3,N,6N].
fw4 and fw8 are the requested ones; fw1 and fw2 are the two tiny levels the whole
networks hit at 64x128 (levels 5 and 4). Also stored per sub-case: output.face_id_fw<N>
[2N,4N] (0..5 = F R B L U D, as float) and output.grid_fw<N> [2N,4N,3] (u, v, face/2.5-1).

Sub-case "spec": channel 0 of the 4x24 strip that the reference's
`datasets/util.py::Equirec2Cube(8, 16, 4)` makes of the 8x16 image
img[i, j, c] = (16i + 3j + 50c) mod 256 ([1,1,4,24]) -> [1,1,8,16]; rows 0 and 3 equal those the
reference's Cube2Equirec(4, 8, 16) gives (asserted, as are its face-id map and u/v rows; the
values below were read off the reference modules running under PyTorch on CPU).
"""
import numpy as np
import torch

from pano_ref import CubeToErp, case_dir, save_fixture


def c2e_double(c2e, strip):
    with torch.no_grad():
        return c2e(strip.double()).float()


gen = torch.Generator().manual_seed(1020)
t = {}
for fw in (1, 2, 4, 8):
    c2e = CubeToErp(fw)
    cube = torch.randn(2, 3, fw, 6 * fw, generator=gen)
    t[f"input.cube_fw{fw}"] = cube
    t[f"output.equi_fw{fw}"] = c2e_double(c2e, cube)
    t[f"output.face_id_fw{fw}"] = torch.from_numpy(c2e.face_id.astype(np.float32))
    t[f"output.grid_fw{fw}"] = c2e.grid

# the reference Cube2Equirec(face_w=4, equ_h=8, equ_w=16)'s maps and output
c2e = CubeToErp(4)
ids = [[4] * 16] * 2 + [[2, 2, 3, 3, 3, 3, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2]] * 4 + [[5] * 16] * 2
assert np.array_equal(c2e.face_id, np.array(ids))
u0 = [-0.0388, -0.1105, -0.1654, -0.1951, -0.1951, -0.1654, -0.1105, -0.0388,
      0.0388, 0.1105, 0.1654, 0.1951, 0.1951, 0.1654, 0.1105, 0.0388]
v0 = [-0.1951, -0.1654, -0.1105, -0.0388, 0.0388, 0.1105, 0.1654, 0.1951,
      0.1951, 0.1654, 0.1105, 0.0388, -0.0388, -0.1105, -0.1654, -0.1951]
u3 = [0.1989, 0.6682, -0.6682, -0.1989] * 4
v3 = [-0.2028, -0.2392, -0.2392, -0.2028] * 4
for row, u, v in ((0, u0, v0), (3, u3, v3)):
    assert np.allclose(c2e.grid[row, :, 0].numpy(), u, atol=6e-5), row
    assert np.allclose(c2e.grid[row, :, 1].numpy(), v, atol=6e-5), row
spec_strip = torch.tensor([
    [47, 45, 50, 59, 59, 57, 62, 71, 71, 69, 26, 35, 35, 33, 38, 47, 35, 26, 69, 71, 98, 107, 112, 110],
    [63, 64, 68, 75, 75, 76, 80, 87, 87, 88, 44, 51, 51, 52, 56, 63, 33, 14, 50, 62, 100, 119, 131, 119],
    [82, 89, 93, 94, 94, 101, 105, 106, 106, 113, 69, 70, 70, 77, 81, 82, 38, 26, 38, 57, 95, 107, 143, 124],
    [98, 107, 112, 110, 110, 119, 124, 122, 122, 131, 88, 86, 86, 95, 100, 98, 47, 45, 50, 59, 86, 88, 131, 122],
], dtype=torch.float32)[None, None]
spec_out = c2e_double(c2e, spec_strip)
row0 = [30.1942, 27.0347, 25.059, 24.5679, 25.3856, 27.0329, 29.0086, 31.0118,
        32.9882, 34.9914, 36.9671, 38.6144, 39.4321, 38.941, 36.9653, 33.8058]
row3 = [57.7664, 50.6194, 54.6012, 57.7012, 60.0881, 62.6194, 66.6012, 69.7012,
        72.0881, 74.6194, 78.6012, 81.7012, 84.0881, 86.6194, 90.6012, 84.0229]
assert torch.allclose(spec_out[0, 0, 0], torch.tensor(row0), atol=1e-4)
assert torch.allclose(spec_out[0, 0, 3], torch.tensor(row3), atol=1e-4)
t["input.cube_spec"] = spec_strip
t["output.equi_spec"] = spec_out
save_fixture(case_dir(__file__), t, {"case": "c2e"})

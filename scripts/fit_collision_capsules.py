# Copyright 2026 The joint_limits_qp Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Fit the capsules of urdf/ur5e_collision.yaml around ur_description's UR5e collision meshes.

Usage: ``python scripts/fit_collision_capsules.py MESH_DIR`` with ``MESH_DIR`` the
``meshes/ur5e/collision`` folder of ur_description (Universal_Robots_ROS2_Description). Each
mesh is placed in its link's frame by the ``<collision>`` origin of ``urdf/ur_macro.xacro``
(``shoulder_offset`` 0.138, ``elbow_offset`` 0.007 and the wrists' ``visual_offset`` of
``config/ur5e``); along each of the link's three axes the capsule whose axis line minimises the
largest distance of a vertex to it (Nelder-Mead), with the shortest segment keeping every
vertex inside, is found, and the smallest by volume is printed (round the numbers up).
"""

import math
from pathlib import Path
import sys

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

PI = math.pi
#: Mesh file, the <collision> origin (xyz, rpy) in the link's frame, the link.
MESHES = {
    'base_link_inertia': ('base.stl', (0, 0, 0), (0, 0, PI)),
    'shoulder_link': ('shoulder.stl', (0, 0, 0), (0, 0, PI)),
    'upper_arm_link': ('upperarm.stl', (0, 0, 0.138), (PI / 2, 0, -PI / 2)),
    'forearm_link': ('forearm.stl', (0, 0, 0.007), (PI / 2, 0, -PI / 2)),
    'wrist_1_link': ('wrist1.stl', (0, 0, -0.127), (PI / 2, 0, 0)),
    'wrist_2_link': ('wrist2.stl', (0, 0, -0.0997), (0, 0, 0)),
    'wrist_3_link': ('wrist3.stl', (0, 0, -0.0989), (PI / 2, 0, 0)),
}


def read_stl(path):
    """The distinct vertices of a binary STL file."""
    data = Path(path).read_bytes()
    count = int(np.frombuffer(data[80:84], np.uint32)[0])
    record = np.dtype([('normal', '<f4', 3), ('vertices', '<f4', (3, 3)), ('attribute', '<u2')])
    triangles = np.frombuffer(data[84:84 + 50 * count], dtype=record)
    return np.unique(triangles['vertices'].reshape(-1, 3).astype(float), axis=0)


def fit(vertices):
    """``(radius, a, b)`` of the smallest capsule along a coordinate axis holding the points."""
    center = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    best = None
    for axis in np.eye(3):
        e1 = np.cross(axis, (1.0, 0.0, 0.0) if abs(axis[0]) < 0.9 else (0.0, 1.0, 0.0))
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)

        def radius(x, axis=axis, e1=e1, e2=e2):
            w = vertices - (center + x[0] * e1 + x[1] * e2)
            t = w @ axis
            return np.sqrt(((w - np.outer(t, axis)) ** 2).sum(axis=1)).max()

        x = minimize(radius, [0.0, 0.0], method='Nelder-Mead',
                     options={'xatol': 1e-6, 'fatol': 1e-7}).x
        origin = center + x[0] * e1 + x[1] * e2
        r = radius(x)
        w = vertices - origin
        t = w @ axis
        rho = np.sqrt(((w - np.outer(t, axis)) ** 2).sum(axis=1))
        h = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
        low, high = (t + h).min(), (t - h).max()
        if low > high:
            low = high = 0.5 * (low + high)
        volume = PI * r * r * (high - low) + 4.0 / 3.0 * PI * r ** 3
        if best is None or volume < best[0]:
            best = (volume, r, origin + low * axis, origin + high * axis)
    return best[1:]


def main(mesh_dir):
    for link, (name, xyz, rpy) in MESHES.items():
        vertices = read_stl(Path(mesh_dir) / name) @ pin.rpy.rpyToMatrix(*rpy).T + np.array(xyz)
        r, a, b = fit(vertices)
        print(f'{link}: a {np.round(a, 4).tolist()} b {np.round(b, 4).tolist()} '
              f'radius {r:.4f}  (mesh: min {np.round(vertices.min(axis=0), 4).tolist()} '
              f'max {np.round(vertices.max(axis=0), 4).tolist()})')


if __name__ == '__main__':
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])

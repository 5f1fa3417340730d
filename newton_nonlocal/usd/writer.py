# SPDX-License-Identifier: Apache-2.0
"""Time-sampled USD export of particle states (``UsdGeom.Points``), written incrementally."""

from __future__ import annotations

import os

import numpy as np

__all__ = ["ParticleUsdWriter"]


class ParticleUsdWriter:
    """Write particle positions (and optionally static boxes) as a time-sampled USD stage.

    Args:
        path: output ``.usd``/``.usda`` file; folders are created.
        fps: time codes per second of the stage.
        radius [m]: display radius of the points.
        up_axis: "Z" (Newton's default) or "Y".
    """

    def __init__(self, path: str, *, fps: float = 60.0, radius: float = 0.01, up_axis: str = "Z"):
        from pxr import Gf, Sdf, Usd, UsdGeom, Vt

        self._Vt, self._Gf = Vt, Gf
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.path = path
        self.stage = Usd.Stage.CreateNew(path)
        UsdGeom.SetStageUpAxis(self.stage, UsdGeom.Tokens.z if up_axis.upper() == "Z" else UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(self.stage, 1.0)
        self.stage.SetTimeCodesPerSecond(fps)
        self.stage.SetStartTimeCode(0)
        root = UsdGeom.Xform.Define(self.stage, "/World")
        self.stage.SetDefaultPrim(root.GetPrim())
        self.points = UsdGeom.Points.Define(self.stage, "/World/fluid")
        self._radius = float(radius)
        self.frame = 0
        self._Sdf = Sdf

    def add_box(self, name: str, center, half_extents):
        """A static box (e.g. an obstacle) for context."""
        from pxr import UsdGeom

        cube = UsdGeom.Cube.Define(self.stage, f"/World/{name}")
        cube.CreateSizeAttr(2.0)
        x = UsdGeom.XformCommonAPI(cube)
        x.SetTranslate(self._Gf.Vec3d(*map(float, center)))
        x.SetScale(self._Gf.Vec3f(*map(float, half_extents)))

    def write(self, positions: np.ndarray, time_code: float | None = None):
        """Append one frame of positions ``(N, 3)`` [m]."""
        t = float(self.frame if time_code is None else time_code)
        pts = self._Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(positions, dtype=np.float32))
        self.points.GetPointsAttr().Set(pts, t)
        if self.frame == 0:
            self.points.GetWidthsAttr().Set(self._Vt.FloatArray([2.0 * self._radius] * len(positions)))
        self.stage.SetEndTimeCode(t)
        self.frame += 1

    def close(self):
        self.stage.GetRootLayer().Save()

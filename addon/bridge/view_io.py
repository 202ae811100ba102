"""Build :mod:`stc_core.view` views from Blender data (the one projection helper).

:func:`camera_view` turns a scene camera into a :class:`~stc_core.view.CameraView`
whose ``project`` equals ``bpy_extras.object_utils.world_to_camera_view``;
:func:`plane_view` turns an origin and two axes (tuples, numpy or ``mathutils``
vectors) into a :class:`~stc_core.view.PlaneView`.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike

from ...stc_core.matching.view import CameraView, PlaneView
from ..errors import ViewError

__all__ = ["ViewError", "camera_view", "plane_view", "render_size"]


def render_size(scene: bpy.types.Scene) -> tuple[int, int]:
    """Rendered frame size in pixels (resolution times the percentage), at least 1×1."""
    r = scene.render
    pct = r.resolution_percentage / 100.0
    return max(1, round(r.resolution_x * pct)), max(1, round(r.resolution_y * pct))


def camera_view(
    scene: bpy.types.Scene, cam_ob: bpy.types.Object | None, depsgraph: Any
) -> CameraView:
    """The view through camera object *cam_ob* for *scene*'s render settings.

    Parameters
    ----------
    scene : bpy.types.Scene
        Gives the frame size and pixel aspect (they change the projection).
    cam_ob : bpy.types.Object
        A perspective or orthographic camera object.
    depsgraph : bpy.types.Depsgraph
        E.g. ``bpy.context.evaluated_depsgraph_get()``; the camera is read as
        evaluated (animated cameras at the current frame).

    Returns
    -------
    CameraView
        ``world_to_ndc = calc_matrix_camera(...) @ matrix_world.normalized().inverted()``;
        ``camera_matrix`` is the normalized ``matrix_world`` (object scale is ignored,
        as in renders).

    Raises
    ------
    ViewError
        If *cam_ob* is missing, not a camera, or a panoramic camera (not a
        linear projection).
    """
    if cam_ob is None:
        raise ViewError("no camera object given")
    name = getattr(cam_ob, "name", repr(cam_ob))
    if getattr(cam_ob, "type", None) != "CAMERA":
        kind = getattr(cam_ob, "type", type(cam_ob).__name__)
        raise ViewError(f"object {name!r} is not a camera (type {kind})")
    if cam_ob.data.type not in {"PERSP", "ORTHO"}:
        raise ViewError(
            f"camera {name!r} is {cam_ob.data.type}: only perspective and "
            "orthographic cameras can be drawn through"
        )
    cam_eval = cam_ob.evaluated_get(depsgraph)
    width, height = render_size(scene)
    proj = cam_eval.calc_matrix_camera(
        depsgraph,
        x=width,
        y=height,
        scale_x=scene.render.pixel_aspect_x,
        scale_y=scene.render.pixel_aspect_y,
    )
    # Renders (and world_to_camera_view) ignore the camera object's scale.
    world = cam_eval.matrix_world.normalized()
    world_to_ndc = np.array(proj, dtype=np.float64) @ np.array(world.inverted(), dtype=np.float64)
    return CameraView(
        world_to_ndc=world_to_ndc,
        camera_matrix=np.array(world, dtype=np.float64),
        perspective=cam_ob.data.type == "PERSP",
    )


def plane_view(origin: ArrayLike, u: ArrayLike, v: ArrayLike) -> PlaneView:
    """A drawing plane ``(a, b) -> origin + a u + b v`` (accepts ``mathutils`` vectors).

    Examples
    --------
    >>> pv = plane_view((0, 0, 0), (1, 0, 0), (0, 0, 1))
    >>> pv.project([[2.0, 5.0, 3.0]]).tolist()
    [[2.0, 3.0]]
    """
    # PlaneView validates (shape, finiteness, parallel axes) and names the bad field.
    return PlaneView(origin=origin, u=u, v=v)  # type: ignore[arg-type]

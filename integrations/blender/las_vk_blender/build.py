"""las_vk meshes into Blender objects: y-up (the models' frame) to Blender's z-up, smooth
shading with the SDF-gradient normals, at the 3D cursor, named `<category>_<seed>_<i>`."""

from __future__ import annotations

from typing import Any, List

import bpy
import numpy as np

# Shapes of one batch are spaced along x (they are normalised to the unit sphere).
SPACING = 2.2


def _z_up(a: np.ndarray) -> np.ndarray:
    """(x, y, z) y-up to (x, -z, y) z-up."""
    return np.stack([a[:, 0], -a[:, 2], a[:, 1]], axis=1).astype(np.float32)


def mesh_object(context: Any, m: Any, name: str) -> Any:
    verts, faces = _z_up(m.vertices), np.ascontiguousarray(m.faces, dtype=np.int32)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(verts))
    me.vertices.foreach_set("co", verts.ravel())
    me.loops.add(faces.size)
    me.loops.foreach_set("vertex_index", faces.ravel())
    me.polygons.add(len(faces))
    me.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    me.polygons.foreach_set("loop_total", np.full(len(faces), 3, dtype=np.int32))
    me.polygons.foreach_set("use_smooth", np.ones(len(faces), dtype=bool))
    me.update(calc_edges=True)
    me.validate()
    if hasattr(me, "use_auto_smooth"):  # Blender < 4.1: custom normals need auto smooth
        me.use_auto_smooth = True
    me.normals_split_custom_set_from_vertices([tuple(n) for n in _z_up(m.normals)])
    obj = bpy.data.objects.new(name, me)
    context.collection.objects.link(obj)
    return obj


def insert(context: Any, meshes: List[Any]) -> List[Any]:
    """Links one object per mesh into the active collection, selects them, makes the last
    one active."""
    cursor = context.scene.cursor.location.copy()
    for o in context.selected_objects:
        o.select_set(False)
    objects = []
    for i, m in enumerate(meshes):
        obj = mesh_object(context, m, m.name)
        obj.location = (cursor.x + SPACING * i, cursor.y, cursor.z)
        obj.select_set(True)
        objects.append(obj)
    if objects:
        context.view_layer.objects.active = objects[-1]
    return objects

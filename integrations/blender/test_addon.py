"""Headless check of the las-vk add-on:

    blender -b --factory-startup --python-exit-code 1 --python integrations/blender/test_addon.py

Installs the add-on from a zip of integrations/blender/las_vk_blender, enables it, generates
a chair with 2 + 2 steps through its operator (the worker thread and poller the UI uses),
checks the object, cancels a second run, and saves a .blend to a temporary folder. las_vk must
be importable: on sys.path, or in $LAS_VK_BLENDER_SITE (integrations/blender/README.md).
"""

import os
import shutil
import sys
import tempfile
import time

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))


def check(cond, what):
    if not cond:
        raise AssertionError(what)
    print(f"ok: {what}")


def main():
    tmp = tempfile.mkdtemp(prefix="las-vk-blender-")
    try:
        zip_path = shutil.make_archive(os.path.join(tmp, "las_vk_blender"), "zip", HERE, "las_vk_blender")
        bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
        bpy.ops.preferences.addon_enable(module="las_vk_blender")
        import las_vk_blender

        check(hasattr(bpy.types.Scene, "las_vk"), "add-on enabled (scene settings registered)")
        check(hasattr(bpy.types, "VIEW3D_PT_las_vk"), "sidebar panel registered")

        scene = bpy.context.scene
        scene.cursor.location = (1.0, 2.0, 3.0)
        s = scene.las_vk
        s.source, s.category, s.seed, s.num, s.steps, s.sdf_steps = "CATEGORY", "chair", 0, 1, 2, 2
        t0 = time.monotonic()
        result = bpy.ops.lasvk.generate()
        print(f"generated in {time.monotonic() - t0:.1f} s: {result}")
        check(result == {"FINISHED"}, f"operator finished ({las_vk_blender._state['status']})")

        obj = bpy.data.objects.get("chair_0000_0")
        check(obj is not None and obj.type == "MESH", "mesh object chair_0000_0 inserted")
        faces = len(obj.data.polygons)
        check(faces > 1000, f"{faces} faces (> 1000)")
        check(all(p.use_smooth for p in obj.data.polygons), "smooth shading")
        check(tuple(obj.location) == (1.0, 2.0, 3.0), "placed at the 3D cursor")
        check(obj.name in bpy.context.collection.objects, "linked into the active collection")
        dims = obj.dimensions
        check(max(dims) <= 2.0 + 1e-4 and min(dims) > 0.05, f"unit-sphere sized ({tuple(round(d, 3) for d in dims)})")

        # Cancel: the same worker, stopped after its first step; nothing inserted.
        before = len(bpy.data.objects)
        job = las_vk_blender.job.Job(dict(category="table", steps=50, sdf_steps=2))
        job.cancel()
        while not job.poll():
            time.sleep(0.05)
        check(job.cancelled and job.error is None and not job.meshes, "a cancelled job ends cleanly")
        check(len(bpy.data.objects) == before, "a cancelled job inserts nothing")

        blend = os.path.join(tmp, "las_vk_test.blend")
        bpy.ops.wm.save_as_mainfile(filepath=blend)
        check(os.path.getsize(blend) > 0, f"saved {blend}")

        bpy.ops.preferences.addon_disable(module="las_vk_blender")
        check(not hasattr(bpy.types.Scene, "las_vk"), "add-on disabled cleanly (session closed)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


main()
print("las-vk add-on test passed")

"""las-vk for Blender: LAS-Diffusion shapes from a category or a sketch, generated on the
GPU through Vulkan by the `las_vk` Python package, inserted at the 3D cursor.

The package (an abi3 wheel, with numpy) is found on sys.path, or in the folder of the
add-on's preference "Python packages" ($LAS_VK_BLENDER_SITE overrides it); see
integrations/blender/README.md.
"""

bl_info = {
    "name": "las-vk shape generation",
    "author": "las-vk",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > las-vk",
    "description": "Generate 3D shapes (LAS-Diffusion) from a category or a sketch",
    "category": "Add Mesh",
}

import os
import sys

import bpy

from . import job as _job

_CATEGORIES = ["chair", "table", "car", "airplane", "rifle"]
_VIEWS = ["left", "side-left", "front", "side-right", "right", "none"]
# The running job (one at a time) and the status line of the last one.
_state = {"job": None, "status": ""}


def _site_folder(context=None):
    env = os.environ.get("LAS_VK_BLENDER_SITE")
    if env:
        return env
    try:
        prefs = (context or bpy.context).preferences.addons[__name__].preferences
        return bpy.path.abspath(prefs.site_packages) if prefs.site_packages else ""
    except (KeyError, AttributeError):
        return ""


def _add_site(context=None):
    folder = _site_folder(context)
    if folder and os.path.isdir(folder) and folder not in sys.path:
        sys.path.insert(0, folder)


class LasVkPreferences(bpy.types.AddonPreferences):
    bl_idname = __name__

    site_packages: bpy.props.StringProperty(
        name="Python packages",
        description="Folder holding las_vk and numpy (pip install --target FOLDER ...), if Blender's Python lacks them",
        subtype="DIR_PATH",
        default="",
    )

    def draw(self, context):
        self.layout.prop(self, "site_packages")


class LasVkSettings(bpy.types.PropertyGroup):
    source: bpy.props.EnumProperty(
        name="Condition",
        items=[("CATEGORY", "Category", "A shape category"), ("SKETCH", "Sketch", "A line drawing")],
        default="CATEGORY",
    )
    category: bpy.props.EnumProperty(
        name="Category", items=[(c, c.capitalize(), "") for c in _CATEGORIES], default="chair"
    )
    sketch: bpy.props.StringProperty(name="Sketch", description="PNG or JPEG line drawing", subtype="FILE_PATH")
    view: bpy.props.EnumProperty(
        name="View",
        description="The camera the sketch was drawn from",
        items=[(v, v.replace("-", " ").capitalize(), "") for v in _VIEWS],
        default="front",
    )
    seed: bpy.props.IntProperty(name="Seed", min=0, default=0)
    num: bpy.props.IntProperty(name="Number", description="Shapes in one batch", min=1, max=64, soft_max=8, default=1)
    steps: bpy.props.IntProperty(name="Steps", description="Occupancy diffusion steps", min=1, max=1000, default=50)
    sdf_steps: bpy.props.IntProperty(name="SDF steps", description="SDF diffusion steps", min=1, max=1000, default=20)
    guidance: bpy.props.FloatProperty(name="Guidance", min=0.0, soft_max=10.0, default=1.0)
    progress: bpy.props.FloatProperty(name="Progress", subtype="PERCENTAGE", min=0.0, max=100.0, default=0.0)

    def request(self):
        r = dict(num=self.num, seed=self.seed, steps=self.steps, sdf_steps=self.sdf_steps, guidance=self.guidance)
        if self.source == "SKETCH":
            r.update(sketch=bpy.path.abspath(self.sketch), view=self.view)
        else:
            r.update(category=self.category)
        return r


def _redraw(context):
    for window in context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


class LASVK_OT_generate(bpy.types.Operator):
    """Generate shapes with las-vk (off the UI thread; Esc or Cancel stops it)"""

    bl_idname = "lasvk.generate"
    bl_label = "Generate"
    bl_options = {"REGISTER", "UNDO"}

    _timer = None

    @classmethod
    def poll(cls, context):
        return _state["job"] is None

    def _start(self, context):
        settings = context.scene.las_vk
        if settings.source == "SKETCH" and not settings.sketch:
            self.report({"ERROR"}, "choose a sketch image")
            return False
        _add_site(context)
        try:
            import las_vk  # noqa: F401 - only to report a missing package here
        except ImportError as e:
            self.report({"ERROR"}, f"las_vk is not importable ({e}): see the add-on's README")
            return False
        settings.progress = 0.0
        _state["job"] = _job.Job(settings.request())
        _state["status"] = "generating"
        return True

    def _finish(self, context):
        job = _state["job"]
        _state["job"] = None
        context.scene.las_vk.progress = 100.0 * job.fraction
        if job.cancelled:
            _state["status"] = "cancelled"
            self.report({"WARNING"}, "las-vk: cancelled")
            return {"CANCELLED"}
        if job.error is not None:
            _state["status"] = job.error
            self.report({"ERROR"}, f"las-vk: {job.error}")
            return {"CANCELLED"}
        from . import build

        objects = build.insert(context, job.meshes)
        faces = sum(len(m.faces) for m in job.meshes)
        _state["status"] = f"{len(objects)} shape(s), {faces} triangles"
        self.report({"INFO"}, f"las-vk: {_state['status']}")
        return {"FINISHED"}

    def execute(self, context):
        # Scripts and background mode: the same worker, waited for here.
        if not self._start(context):
            return {"CANCELLED"}
        import time

        while not _state["job"].poll():
            time.sleep(0.05)
        return self._finish(context)

    def invoke(self, context, event):
        if not self._start(context):
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = _state["job"]
        if event.type == "ESC":
            job.cancel()
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        context.scene.las_vk.progress = 100.0 * job.fraction
        context.window_manager.progress_update(int(100 * job.fraction))
        _redraw(context)
        if not job.poll():
            return {"RUNNING_MODAL"}
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        return self._finish(context)


class LASVK_OT_cancel(bpy.types.Operator):
    """Stop the running generation after its current step"""

    bl_idname = "lasvk.cancel"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        return _state["job"] is not None

    def execute(self, context):
        _state["job"].cancel()
        return {"FINISHED"}


class VIEW3D_PT_las_vk(bpy.types.Panel):
    bl_label = "las-vk"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "las-vk"

    def draw(self, context):
        s = context.scene.las_vk
        layout = self.layout
        layout.use_property_split = True
        running = _state["job"] is not None
        col = layout.column()
        col.enabled = not running
        col.prop(s, "source", expand=True)
        if s.source == "SKETCH":
            col.prop(s, "sketch")
            col.prop(s, "view")
        else:
            col.prop(s, "category")
        col.prop(s, "seed")
        col.prop(s, "num")
        col.prop(s, "steps")
        col.prop(s, "sdf_steps")
        col.prop(s, "guidance")
        if running:
            job = _state["job"]
            row = layout.row()
            row.enabled = False
            row.prop(s, "progress", text=job.stage, slider=True)
            layout.operator(LASVK_OT_cancel.bl_idname, icon="CANCEL")
        else:
            layout.operator(LASVK_OT_generate.bl_idname, icon="MESH_MONKEY")
            if _state["status"]:
                layout.label(text=_state["status"])


_CLASSES = (LasVkPreferences, LasVkSettings, LASVK_OT_generate, LASVK_OT_cancel, VIEW3D_PT_las_vk)


def register():
    for c in _CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.las_vk = bpy.props.PointerProperty(type=LasVkSettings)


def unregister():
    job = _state["job"]
    if job is not None:
        job.cancel()
        import time

        while not job.poll():
            time.sleep(0.05)
        _state["job"] = None
    _job.close_session()
    del bpy.types.Scene.las_vk
    for c in reversed(_CLASSES):
        bpy.utils.unregister_class(c)

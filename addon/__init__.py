"""The Blender add-on: live armature driving, recording and baking from low-cost sensors.

A thin shell over the core (``mocap_core``, a sibling package, through its public API):
settings in :mod:`.properties`, runtime state in :mod:`.runtime`, what follows a setting's
change in :mod:`.scene_setup`, the armature side of retargeting in :mod:`.rig`, keying in
:mod:`.keying`, baking in :mod:`.bake`, panels and operators. :func:`register` /
:func:`unregister` add and remove every class, the ``Scene.lowcost_mocap`` settings, the
``bpy.app.handlers`` entries and the strapping picture, load the pretrained model (from a
timer: the enabling context can touch no scene), and stop what is running.
"""

import bpy
import bpy.utils.previews

from . import operators, panels, properties, runtime, scene_setup

CLASSES = (*properties.CLASSES, *operators.CLASSES, *panels.CLASSES)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(CLASSES)


def _load_previews():
    """The add-on's preview collection with the strapping pictures (``strapping``, and one a
    sensor: ``strapping-<n>``) that the extension ships."""
    previews = bpy.utils.previews.new()
    for path in sorted(runtime.IMAGES.glob("strapping*.png")):
        previews.load(path.stem, str(path), 'IMAGE')
    return previews


def _set_up_scene():
    """After enabling: the current scene gets the pretrained model (a timer's first call)."""
    scene = getattr(bpy.context, "scene", None)
    if scene is not None and hasattr(scene, "lowcost_mocap"):
        scene_setup.file_loaded(scene)
        operators.common.redraw_sidebar()
    return None


def register():
    """Register the settings, operators, panels, the handlers and the strapping picture; the
    pretrained model is looked for now and loaded from a timer."""
    _register_classes()
    properties.attach()
    operators.live.add_handlers()
    runtime.state.previews = _load_previews()
    runtime.state.find_bundled_model()
    bpy.app.timers.register(_set_up_scene, first_interval=0.1)


def unregister():
    """Stop the live session and remove everything :func:`register` added."""
    if bpy.app.timers.is_registered(_set_up_scene):
        bpy.app.timers.unregister(_set_up_scene)
    operators.live.end_live("the add-on was disabled", undo=False)
    runtime.state.shutdown()
    operators.live.remove_handlers()
    if runtime.state.previews is not None:
        bpy.utils.previews.remove(runtime.state.previews)
        runtime.state.previews = None
    properties.detach()
    _unregister_classes()

"""The add-on's operators (``mocap.*``), one module per concern."""

from . import bake, devices, live, model, rig

CLASSES = (*model.CLASSES, *devices.CLASSES, *rig.CLASSES, *live.CLASSES, *bake.CLASSES)

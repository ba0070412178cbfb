"""The add-on's operators (``lowcost_mocap.*``), one module per concern."""

from . import bake, calibration, devices, live, model, rig, start

CLASSES = (*start.CLASSES, *model.CLASSES, *devices.CLASSES, *calibration.CLASSES,
           *rig.CLASSES, *live.CLASSES, *bake.CLASSES)

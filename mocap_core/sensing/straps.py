"""Where along its bone a sensor is strapped: a layout's sensors moved along their bones' axes.

People strap a remote near the wrist or the ankle as often as mid-bone, and an accelerometer's
reading depends on where it sits (the farther from the joint, the more of the bone's angular
motion it feels). A *fraction* ``f`` places a sensor at ``f`` of its bone's segment (the offset
of the bone's first child, else its end site, :func:`~.randomized.segment_vector`): 0 at the
bone's joint, 1 at the next. Moving a sensor along its bone keeps what the layout has across
the bone (a strap's displacement off the axis) and its mounting rotation. Numpy only.
"""

import numpy as np

from .layout import SensorLayout, SensorSpec
from .randomized import segment_vector


def along_bones(layout, skeleton, fractions):
    """``layout`` with sensor ``i`` moved along its bone's axis to ``fractions[i]`` of the bone
    (``fractions (S,)``; a None entry, or a bone without a segment on ``skeleton``, leaves the
    sensor where it is): the offset's component along the segment replaced, the rest kept."""
    if len(fractions) != len(layout.sensors):
        raise ValueError(f"{len(fractions)} fractions for {len(layout.sensors)} sensors")
    specs = []
    for spec, joint, fraction in zip(layout.sensors, layout.resolve(skeleton), fractions):
        segment = segment_vector(skeleton, int(joint))
        length = 0.0 if segment is None else float(np.linalg.norm(segment))
        if fraction is None or length < 1e-9:
            specs.append(spec)
            continue
        offset = np.asarray(spec.offset, dtype=np.float64)
        along = float(np.dot(offset, segment)) / (length * length)
        offset = offset + (float(fraction) - along) * segment
        specs.append(SensorSpec(spec.name, spec.bone, tuple(offset), spec.rotation, spec.device))
    return SensorLayout(specs)


def strap_fractions(layout, skeleton):
    """``(S,) float64``: where each sensor of ``layout`` sits along its bone (the offset's
    component along the segment over the segment's length; NaN for a bone without one)."""
    out = np.full(len(layout.sensors), np.nan)
    for i, (spec, joint) in enumerate(zip(layout.sensors, layout.resolve(skeleton))):
        segment = segment_vector(skeleton, int(joint))
        if segment is not None and np.dot(segment, segment) > 1e-18:
            out[i] = float(np.dot(spec.offset, segment)) / float(np.dot(segment, segment))
    return out

"""Mounting calibration: a short routine of still poses, found automatically in a recording, and
each sensor's mounting rotation on its bone solved from the direction of gravity.

A still accelerometer reads gravity's reaction, 1 g along the world's up axis, in its own frame:
``d = R_mount^T R_bone^T up`` (``R_bone``: the bone's world orientation, ``R_mount``: sensor ->
bone). In a known pose the routine fixes ``R_bone^T up = b``, the up direction in the bone frame,
so each still pose gives one pair ``b = R_mount d``. One pose leaves the turn about gravity
unknown; two or more poses in which the segment points in clearly different directions relative
to gravity fix all three degrees of freedom.

- :mod:`.routine`: the poses, their timing, the guided steps, the routine as a take and the
  direction of gravity in each pose;
- :mod:`.still_phases`: the still phases of a recording;
- :mod:`.solver`: the phases matched to the poses, each sensor's mounting fitted, swaps and
  warnings (:func:`~.solver.calibrate` -> :class:`~.solver.CalibrationResult`);
- :mod:`.wording`: the recommended strapping and a sensor's fit in words.

Numpy and scipy, no ``bpy``.
"""

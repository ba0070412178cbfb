"""The live path: a sensor source driving a rig frame by frame, and the takes recorded from it.

:mod:`.session` (one timer tick: the newest frame to a pose written on the rig),
:mod:`.recorder` (a take on its own thread), :mod:`.background` (a source that is slow to
make, made on a thread), :mod:`.stats` (the figures a live panel shows). The model's synthesis
comes from :mod:`mocap_core.host_synthesis`. No Blender here: the rig is reached through a
handle and a writer the caller gives (the add-on's).
"""

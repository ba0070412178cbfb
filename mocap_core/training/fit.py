"""Training: fit a method on a motion database into a model package ready to save.

The one place the command line (``train``, ``compare``, ``demo``), the evaluation scripts and the
Blender add-on's training job turn a :class:`~mocap_core.database.Database` into a
:class:`~mocap_core.modelfile.ModelPackage`.
"""

import numpy as np

from ..methods.registry import create_model
from ..modelfile import ModelPackage
from ..root_features import database_root


def fit_package(method, database, source="", **params):
    """Fit ``method`` (a key of :data:`~mocap_core.methods.registry.METHODS`) with ``params`` on
    a :class:`~mocap_core.database.Database` -> :class:`~mocap_core.modelfile.ModelPackage`.

    The model learns the database's readings, poses, takes, joint names, sensor layout and
    frame rate. The rest root position is ``(0, median root height, 0)`` m of the database; the
    foot heights are the database's (:func:`~mocap_core.root_features.database_root`). The
    training metadata holds ``database`` (``source``, the file name), ``database_seed``,
    ``takes`` (names) and ``frames``: :func:`~mocap_core.evaluation.runner.training_seeds` reads
    them.
    """
    model = create_model(method, **params).fit(database)
    height = float(np.median(database.root_position[:, 1])) if database.n_frames else 0.0
    foot_heights = database_root(database)[1]
    return ModelPackage(model=model, skeleton=database.skeleton,
                        joint_names=list(database.joint_names), layout=database.layout,
                        fps=database.fps, rest_root_position=np.array([0.0, height, 0.0]),
                        metadata={"database": str(source), "database_seed": int(database.seed),
                                  "takes": list(database.take_names),
                                  "frames": int(database.n_frames)},
                        foot_heights=foot_heights if len(foot_heights) else None)

"""Helpers for the add-on tests: import the repository as the extension package, isolate bpy.

Outside an extension install the repository is not a package; :func:`import_addon` registers
it as the package ``lowcost_mocap`` (``scripts/repo_package.py``) and imports
``lowcost_mocap.addon``, so the add-on's relative ``..mocap_core`` imports resolve as they do in
``bl_ext.<repo>.lowcost_mocap``. ``BLENDER_USER_RESOURCES`` points at a temporary folder before
bpy is first imported; if another test file imported bpy earlier, that import decided it.
"""

import atexit
import importlib
import os
import shutil
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("bpy")  # every module using these helpers tests the add-on: skipped without bpy

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT / "scripts"))
from repo_package import import_repository_package  # noqa: E402

_TEMP = Path(tempfile.gettempdir()) / f"mocap-addon-tests-{os.getpid()}"
atexit.register(shutil.rmtree, _TEMP, True)


@pytest.fixture(scope="session", autouse=True)
def remove_addon_temp_dir():
    """Remove the private temporary folder at the end of the session (the conftest's exit guard
    leaves with ``os._exit``, which skips ``atexit``). Import it into each test module."""
    yield
    shutil.rmtree(_TEMP, ignore_errors=True)
os.environ.setdefault("BLENDER_USER_RESOURCES", str(_TEMP / "blender-user"))


def import_addon():
    """The add-on package ``lowcost_mocap.addon`` (imported from this repository)."""
    import_repository_package()
    return importlib.import_module("lowcost_mocap.addon")


class Clock:
    """A settable clock (s) for sources, sessions and calibration runs."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class PanelRecorder:
    """Stands in for ``UILayout`` (none exists in background mode): checks that every property
    and operator drawn exists, and records the labels' text, the operators' ids, the text their
    buttons show, and in ``drawn`` everything in order (property names, operator ids, label
    texts, "progress" for a progress bar)."""

    def __init__(self):
        self.labels = []
        self.operators = []
        self.operator_texts = []
        self.operator_properties = []
        self.drawn = []

    def _child(self, *args, **kwargs):
        return self

    box = column = row = split = _child

    def panel_prop(self, data, name):
        """A layout panel: its header, and its body when ``data.name`` (its open state) is
        True (else None)."""
        self.prop(data, name)
        return self, (self if getattr(data, name) else None)

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.drawn.append(name)

    def prop_search(self, data, name, search_data, search_name, **kwargs):
        self.prop(data, name)
        assert search_name in search_data.bl_rna.properties

    def operator(self, idname, **kwargs):
        import bpy

        module, name = idname.split(".")
        assert hasattr(bpy.types, f"{module.upper()}_OT_{name}"), idname
        assert getattr(getattr(bpy.ops, module), name).poll is not None
        self.operators.append(idname)
        self.operator_texts.append(kwargs.get("text"))
        self.operator_properties.append(SimpleNamespace())
        self.drawn.append(idname)
        return self.operator_properties[-1]

    def template_icon(self, icon_value=0, scale=1.0):
        self.drawn.append(("icon", icon_value))

    def label(self, text="", **kwargs):
        self.labels.append(text)
        self.drawn.append(text)

    def progress(self, **kwargs):
        self.labels.append(kwargs.get("text", ""))
        self.drawn.append("progress")


@pytest.fixture
def registered():
    """The add-on registered on an empty scene -> its settings (``Scene.lowcost_mocap``);
    unregistered at the end, a training job the test left forgotten first. Import it into the
    test module to use it."""
    import bpy

    addon = import_addon()
    from lowcost_mocap.addon import runtime

    empty_scene()
    addon.register()
    yield bpy.context.scene.lowcost_mocap
    runtime.state.training = None
    addon.unregister()
    assert not any(cls.is_registered for cls in addon.CLASSES)


def temp_dir():
    """The tests' private temporary folder (created on first use, removed at the end)."""
    _TEMP.mkdir(parents=True, exist_ok=True)
    return _TEMP


def empty_scene():
    """Reset Blender to an empty factory scene; returns ``bpy.context.scene``."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


def make_armature(name, bones):
    """An armature object ``name`` linked to the scene, with ``bones``.

    ``bones``: list of ``(bone name, parent name or None, head (3,), tail (3,), roll rad)``
    in armature space, parents first. Returns the object (in object mode).
    """
    import bpy

    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    for bone_name, parent, head, tail, roll in bones:
        edit_bone = data.edit_bones.new(bone_name)
        edit_bone.head, edit_bone.tail, edit_bone.roll = head, tail, roll
        if parent:
            edit_bone.parent = data.edit_bones[parent]
    bpy.ops.object.mode_set(mode='OBJECT')
    return obj


def world_rotations(obj, bone_names):
    """Posed and rest world orientations of ``bone_names``: two ``(B, 4)`` wxyz arrays."""
    import bpy

    bpy.context.view_layer.update()
    world = obj.matrix_world.to_3x3().normalized()
    posed = [tuple((world @ obj.pose.bones[b].matrix.to_3x3()).to_quaternion()) for b in bone_names]
    rest = [tuple((world @ obj.data.bones[b].matrix_local.to_3x3()).to_quaternion())
            for b in bone_names]
    return np.array(posed), np.array(rest)


def random_unit_quaternions(rng, shape, max_angle=1.2):
    """Random unit quaternions ``shape + (4,)`` wxyz, rotation angles up to ``max_angle`` rad."""
    axes = rng.normal(size=tuple(shape) + (3,))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    angles = rng.uniform(0.0, max_angle, size=tuple(shape) + (1,))
    return np.concatenate([np.cos(angles / 2), np.sin(angles / 2) * axes], axis=-1)


def shortest_takes(n):
    """Paths of the ``n`` shortest embedded CMU takes (few frames: fast databases)."""
    from lowcost_mocap.mocap_core.data import cmu_index

    return [info.path for info in sorted(cmu_index(), key=lambda info: info.frames)[:n]]


def small_model_files(method="knn"):
    """A model trained on the 2 shortest embedded takes and a sensor CSV of the 3rd take.

    Built once per process; returns ``(model path, sensor CSV path, bvh path of the CSV's take)``.
    """
    folder = temp_dir() / f"model-{method}"
    model_path, csv_path = folder / "model.npz", folder / "take.csv"
    takes = shortest_takes(3)
    if not model_path.exists():
        from lowcost_mocap.mocap_core import fit_package
        from lowcost_mocap.mocap_core import build_database, read_take
        from lowcost_mocap.mocap_core import save_model
        from lowcost_mocap.mocap_core.sensorfile import write_sensor_csv
        from lowcost_mocap.mocap_core import SensorLayout, simulate_readings

        folder.mkdir(parents=True, exist_ok=True)
        database = build_database(takes[:2], progress=False)
        save_model(model_path, fit_package(method, database))
        motion, _ = read_take(takes[2])
        layout = SensorLayout.default()
        frames = simulate_readings(motion, layout, seed=1, fps=60.0)
        write_sensor_csv(csv_path, np.arange(len(frames)) / 60.0, frames, layout.names)
    return model_path, csv_path, takes[2]


def cmu_rig(name="Rig", prefix="mixamorig:"):
    """A Mixamo-named armature on the model's CMU skeleton, with its own bone axes and rolls.

    Every joint of the model's skeleton becomes ``prefix + name`` (Left/Right kept), bones point
    along +X of the parent with varying rolls, so rest axes differ from the model's armature.
    """
    import bpy

    from lowcost_mocap.addon import rig
    from lowcost_mocap.mocap_core import load_model

    model_path, _, _ = small_model_files()
    skeleton = load_model(model_path).skeleton
    source = rig.build_armature(skeleton, name + "_src", bpy.context.scene.collection)
    bones = []
    for j, joint in enumerate(skeleton.names):
        bone = source.data.bones[joint]
        head = tuple(bone.head_local)
        tail = (head[0] + 0.05 + 0.01 * (j % 3), head[1] + 0.03, head[2] - 0.02 * (j % 2))
        parent = skeleton.parents[j]
        bones.append((prefix + joint, prefix + skeleton.names[parent] if parent >= 0 else None,
                      head, tail, 0.3 * j))
    bpy.data.objects.remove(source)
    return make_armature(name, bones)

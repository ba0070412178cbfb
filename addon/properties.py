"""The add-on's settings: one PropertyGroup per concern, gathered on ``Scene.lowcost_mocap``.

Model (load / train), source (simulated BVH take, sensor file, Wii Remotes), rig and bone map,
live and recording, bake. Settings only, what the user sets (and the calibration the sensor rows
keep): the loaded model, training and its progress, the Wii Remote scan and what it found, the
sensors' live status, the live session and device threads are runtime state kept by
:mod:`.runtime`, never saved in the .blend. A setting whose change has consequences (a model
file to load, a rig whose bone map to fill, a file whose mounts the panels mention) calls
:mod:`.scene_setup` from its update callback.
"""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, PointerProperty, StringProperty)

from ..mocap_core import DEFAULT_METHOD, METHODS, cmu_index, none_toggle
from . import runtime, scene_setup


#: The methods a model can be trained with (static: Blender must keep the item strings alive).
METHOD_ITEMS = [(spec.name, spec.name, spec.summary) for spec in METHODS.values()]


def training_properties(option):
    """The Blender properties of a method's exposed parameter (an
    :class:`~mocap_core.methods.registry.Option`) -> ``{name: property}``: its kind, bounds,
    default and help; an optional integer (None: chosen by the method) also gets its None
    toggle (:func:`~.training.none_toggle`, named after ``Param.none_label``: "Auto (BIC)"),
    on when None is the default, and its number field then shows the lowest value."""
    param, default = option.param, option.default
    common = {"name": option.label, "description": param.help}
    if param.kind is float:
        return {option.name: FloatProperty(default=default, min=param.low, max=param.high,
                                           precision=4, **common)}
    if param.kind is not int:
        items = [(choice, choice, "") for choice in param.choices]
        return {option.name: EnumProperty(items=items, default=default, **common)}
    number = IntProperty(default=param.low if default is None else default, min=param.low,
                         max=param.high, **common)
    toggle = none_toggle(option)
    if toggle is None:
        return {option.name: number}
    meaning = param.none_label or "the method's choice"
    return {option.name: number, toggle: BoolProperty(
        name=meaning[:1].upper() + meaning[1:], default=default is None,
        description=f"{option.label}: {meaning} (the number is not used)")}


def _training_group(spec):
    """The PropertyGroup of the training parameters ``spec`` exposes (one per method)."""
    annotations = {name: prop for option in spec.options()
                   for name, prop in training_properties(option).items()}
    return type(f"MocapTrain_{spec.name}", (bpy.types.PropertyGroup,),
                {"__annotations__": annotations,
                 "__doc__": f"Training parameters of '{spec.name}'"})


#: Method name -> its training PropertyGroup (generated from the registry).
TRAINING_GROUPS = {name: _training_group(spec) for name, spec in METHODS.items()}

MocapTrainingSettings = type("MocapTrainingSettings", (bpy.types.PropertyGroup,), {
    "__annotations__": {name: PointerProperty(type=group)
                        for name, group in TRAINING_GROUPS.items()},
    "__doc__": "Each method's own training parameters (``train_params.<method>.<parameter>``)"})


class MocapModelSettings(bpy.types.PropertyGroup):
    """The model file, and what to train a new one from (each method's own parameters in
    ``train_params``)."""

    filepath: StringProperty(
        name="Model File", subtype='FILE_PATH', update=scene_setup.model_file_changed,
        description="Model file (.npz) written by 'mocap train' or Train (empty: the "
                    "pretrained model that comes with the add-on)")
    train_input: StringProperty(
        name="Training Data", subtype='FILE_PATH',
        description="A database file (.npz) or a folder of BVH takes to train from")
    method: EnumProperty(name="Method", items=METHOD_ITEMS, default=DEFAULT_METHOD,
                         description="Model to train")
    train_params: PointerProperty(type=MocapTrainingSettings)
    seed: IntProperty(name="Seed", default=0, min=0, description="Seed of the sensor simulation")
    default_output: StringProperty(
        name="Default Model File", subtype='FILE_PATH',
        description="Where Train Default Model writes its model (empty: the add-on's folder in "
                    "Blender's user data)")
    show_training: BoolProperty(name="Training", default=False,
                                description="Show the training settings")


def _pin_remote(self, context):
    """A sensor row's remote changed: pin it to that player's serial if the last Scan saw one
    (else no pin)."""
    serials = {player: serial for serial, player in runtime.state.scanned_players().items()}
    self.serial = serials.get(self.remote, "")


class MocapSensorRow(bpy.types.PropertyGroup):
    """One sensor of the layout (``name``): which remote feeds it and its calibrated mount (kept
    with the assignment: a setting, like the remote it belongs to). Its live state is runtime
    state (``runtime.state.sensor_status``)."""

    remote: IntProperty(name="Remote", default=1, min=1, max=4, update=_pin_remote,
                        description="Player number (LED) of the Wii Remote feeding this sensor")
    serial: StringProperty(
        name="Serial", description="Serial number of the remote feeding this sensor, whatever "
                                   "player number it gets (empty: by player number)")
    accelerometer: EnumProperty(name="Accelerometer", default='wiimote', items=[
        ('wiimote', "Remote", "The Wii Remote's own accelerometer"),
        ('nunchuk', "Nunchuk", "The accelerometer of the Nunchuk plugged into it"),
    ])
    mount_key: StringProperty(
        name="Calibrated Device", description="The device on this limb the mount was measured "
                                              "for (empty: not calibrated); another device "
                                              "feeding the sensor makes it void")
    mount_bone: StringProperty(name="Calibrated Bone", description="Bone the mount is on")
    mount_rotation: FloatVectorProperty(name="Mount", size=4, default=(1.0, 0.0, 0.0, 0.0),
                                        description="Measured mounting, sensor to bone (wxyz)")
    mount_residual: FloatProperty(name="Residual", min=0.0,
                                  description="Fit residual of the calibration, degrees")


#: How a Simulated source straps its sensors on (static, as METHOD_ITEMS).
STRAPPING_ITEMS = [
    ('MODEL', "As Trained", "Strapped as the model was trained: the recommended strapping"),
    ('TURNED_90', "Turned 90°", "Every sensor turned 90° about its limb"),
    ('TURNED_180', "Upside Down", "Every sensor turned 180° about its limb"),
    ('LAYOUT', "Layout File", "Strapped as a sensor layout file says"),
]


#: The take a new scene's Simulated source plays: a dance of the embedded takes (15 s: it is
#: simulated in a few seconds once Live starts).
DEMO_TAKE = "05_18"
#: The Simulated source's takes: a BVH file of the user's, or one of the embedded CMU takes
#: (static, as METHOD_ITEMS).
TAKE_ITEMS = [('FILE', "BVH File", "A BVH take of your own (the field below)")] + [
    (info.clip_id, f"{info.clip_id} {info.description}"[:48],
     f"Embedded CMU take {info.clip_id}: {info.description} ({info.frames / 120:.0f} s)")
    for info in sorted(cmu_index(), key=lambda info: info.clip_id)]


class MocapSourceSettings(bpy.types.PropertyGroup):
    """Where the sensor frames come from."""

    kind: EnumProperty(name="Source", default='SIMULATED', update=scene_setup.source_changed,
                       items=[
        ('SIMULATED', "Simulated", "Simulated sensors of a BVH take: no hardware needed"),
        ('FILE', "Sensor File", "Replay a recorded sensor CSV"),
        ('WII', "Wii Remotes", "Four Wii Remotes with Nunchuks over Bluetooth"),
    ])
    sensor_file: StringProperty(name="Sensor File", subtype='FILE_PATH',
                                update=scene_setup.sensor_file_changed,
                                description="Sensor CSV to replay")
    take: EnumProperty(name="Take", items=TAKE_ITEMS, default=DEMO_TAKE,
                       description="The take whose sensors are simulated")
    bvh_file: StringProperty(name="BVH Take", subtype='FILE_PATH',
                             description="BVH take whose sensors are simulated (Take: BVH File)")
    seed: IntProperty(name="Seed", default=0, min=0, description="Seed of the simulation")
    loop: BoolProperty(name="Loop", default=True,
                       description="Play the simulated take again from its start after its end "
                                   "(off: Live ends with the take)")
    strapping: EnumProperty(name="Strapping", default='MODEL', items=STRAPPING_ITEMS,
                            description="How the simulated sensors are strapped on (Calibrate "
                                        "turns any strapping into the trained one)")
    strapping_file: StringProperty(name="Strapping Layout", subtype='FILE_PATH',
                                   description="Sensor layout (.json) the simulated sensors "
                                               "are strapped as")
    calibration_file: StringProperty(
        name="Calibration Recording", subtype='FILE_PATH',
        description="Sensor CSV of the calibration routine, recorded with the straps of the "
                    "replayed files (Calibrate reads it at once)")
    show_strapping: BoolProperty(name="Strapping Guide", default=False,
                                 description="Show where and which way to strap each sensor on")
    sensors: CollectionProperty(type=MocapSensorRow)
    assignment_path: StringProperty(name="Assignment", subtype='FILE_PATH',
                                    description="Sensor assignment file (.json)")


class MocapBoneMapItem(bpy.types.PropertyGroup):
    """One row of the bone map: ``name`` is the model's joint, ``bone`` the rig's bone."""

    bone: StringProperty(name="Bone", description="Rig bone driven by this joint (empty: none)")


def _is_armature(self, obj):
    return obj.type == 'ARMATURE'


class MocapRigSettings(bpy.types.PropertyGroup):
    """The driven armature and the bone map from the model's joints to its bones."""

    armature: PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature,
                              update=scene_setup.armature_changed,
                              description="Armature driven and baked onto (its bone map is "
                                          "filled from its bone names when chosen)")
    bone_map: CollectionProperty(type=MocapBoneMapItem)
    show_bone_map: BoolProperty(name="Bone Map", default=False,
                                description="Show which rig bone each model joint drives")
    preset_path: StringProperty(name="Preset", subtype='FILE_PATH',
                                description="Bone map preset (.json)")
    in_place: BoolProperty(
        name="In Place", default=False,
        description="Keep the armature over its origin (its height, heading and planted feet "
                    "still move, as in a treadmill clip); off: it travels through the scene as "
                    "the performer does. Read when Live starts (Back to Origin while live) and "
                    "when a Bake starts")


class MocapLiveSettings(bpy.types.PropertyGroup):
    """Live driving and recording options (whether it runs, and its figures, are runtime
    state: :mod:`.runtime`, never saved in the .blend)."""

    take_dir: StringProperty(name="Takes Folder", subtype='DIR_PATH', default="//takes/",
                             description="Where each take's sensor CSV is written")
    take_name: StringProperty(name="Take", default="Take",
                              description="Name of the next recorded action and its sensor CSV "
                                          "(read when Record is pressed)")


class MocapBakeSettings(bpy.types.PropertyGroup):
    """Baking a take straight into an action."""

    input: EnumProperty(name="Bake", default='SOURCE', items=[
        ('SOURCE', "Source Take", "The Source panel's take: its simulated take or sensor file"),
        ('FILE', "Sensor File", "A sensor CSV of its own (the field below), e.g. a recorded "
                                "take"),
    ], description="What is baked")
    sensor_file: StringProperty(name="Sensor File", subtype='FILE_PATH',
                                update=scene_setup.sensor_file_changed,
                                description="Sensor CSV to bake")
    mounts_file: StringProperty(
        name="Mounts", subtype='FILE_PATH',
        description="Sensor mounts (.json) to apply (empty: the take's own, TAKE.mounts.json "
                    "beside it, if there is one)")
    action_name: StringProperty(name="Action", default="Mocap",
                                description="Name of the new action")
    timing: EnumProperty(name="Keys", default='SCENE', items=[
        ('SCENE', "Scene Rate", "Keep the scene's frame rate: the take is resampled to a key "
                                "on every scene frame"),
        ('TAKE', "Take Rate", "Set the scene's frame rate to the take's (60 fps): a key on "
                              "every sensor frame"),
    ], description="Keys on whole scene frames, at the scene's rate or the take's")
    set_range: BoolProperty(name="Set Frame Range", default=True,
                            description="Set the scene's start and end frames to the take's")
    as_live: BoolProperty(
        name="As Live", default=False,
        description="Solve the take frame by frame exactly as Live shows it; off: solve the "
                    "whole take at once, looking ahead (steadier), as a recorded take allows")


class MocapSettings(bpy.types.PropertyGroup):
    """All of the add-on's settings (``Scene.lowcost_mocap``)."""

    model: PointerProperty(type=MocapModelSettings)
    source: PointerProperty(type=MocapSourceSettings)
    rig: PointerProperty(type=MocapRigSettings)
    live: PointerProperty(type=MocapLiveSettings)
    bake: PointerProperty(type=MocapBakeSettings)


#: In registration order (groups before the groups that point to them).
CLASSES = (*TRAINING_GROUPS.values(), MocapTrainingSettings, MocapModelSettings,
           MocapSensorRow, MocapSourceSettings,
           MocapBoneMapItem, MocapRigSettings, MocapLiveSettings, MocapBakeSettings, MocapSettings)


def attach():
    """Add ``Scene.lowcost_mocap`` (after the classes are registered)."""
    bpy.types.Scene.lowcost_mocap = PointerProperty(type=MocapSettings)


def detach():
    """Remove ``Scene.lowcost_mocap`` (before the classes are unregistered)."""
    del bpy.types.Scene.lowcost_mocap

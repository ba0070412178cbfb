"""Drive the installed extension in a real Blender window, as a user would, and check it.

The first run: the extension disabled and enabled again, then the Mocap tab, Try the Demo, Start
Live, Record and Stop Recording, timed from the enabling to the keyed take (clicks counted; the
take's root moves), Back to Origin; Ctrl+Z after the recording (the take stays) and redo; the subpanels opened (the strapping
picture); a Bake of 10,000 frames with Blender's redraws counted while it runs (keys on whole
frames, the root's location, the frame range and the active action set), a short take baked
offline, As Live and In Place, and one stopped by Esc; a calibration of a
Simulated source strapped 90 degrees off and one with the forearm remotes swapped; Live on a
sensor file through a rename, undo, redo, deleting the armature, a take recorded to the end of
the replay and a file load; a Scan without remotes and its setup steps copied; training from the
Model panel (a short ``lle``; a small ``guided``, its progress per epoch; Train Default Model:
its expected time, Blender's autosave meanwhile, Cancel). Screenshots of the sidebar at its default width
and of the whole window go to ``--out``. The inputs are made from the extension's own embedded
takes: nothing else is needed. From the repository (``BLENDER_USER_RESOURCES`` set to a scratch
folder keeps your own preferences apart; in a chroot give the paths as it sees them)::

    .venv/bin/python scripts/build_extension.py --platform linux-x64
    blender --command extension install-file -r user_default -e \\
        out/extension/lowcost_mocap-0.1.0-linux_x64.zip
    xvfb-run -a -s "-screen 0 1280x720x24" blender --enable-event-simulate \\
        --python scripts/blender_ui_check.py -- --out out/ui-check

It needs a window with an event loop (Xvfb: ``xvfb-run``), Blender's ``--enable-event-simulate``
(the Esc and Return key presses) and imagemagick's ``import`` (screenshots of the X display:
Blender's own screenshot is black under software GL). Prints one line per check, writes
``report.json`` (checks and figures) and the screenshots to ``--out``, and exits with status 1
if a check failed.
"""

import argparse
import glob
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import addon_utils
import bpy

ADDON = "bl_ext.user_default.lowcost_mocap"
#: At most this many pages of the sidebar per screenshot series (the series stops at the
#: bottom); each page overlaps the one before by a scroll up of this many steps.
SIDEBAR_PAGES = 8
PAGE_OVERLAP = 40
#: Frames of the bake whose responsiveness is checked.
BAKE_FRAMES = 10_000
#: How long the recorded take of the first run lasts, s.
FIRST_TAKE_S = 3.0
#: Blender's shortest autosave interval, min, and how long past it to wait for the file, s.
AUTOSAVE_MINUTES = 1
AUTOSAVE_WAIT_S = 150


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    parser = argparse.ArgumentParser(prog="blender_ui_check.py")
    parser.add_argument("--out", type=Path, default=Path.cwd() / "out" / "ui-check",
                        help="where the screenshots and report.json go")
    parser.add_argument("--only", nargs="+", choices=SECTIONS, default=SECTIONS,
                        help="run these parts only (default: all; training is the longest)")
    return parser.parse_args(argv)


class Checks:
    """The checks' outcomes: one line each on stdout, all of them in ``report.json``."""

    def __init__(self, out):
        self.out = out
        self.results = []
        self.figures = {}

    def check(self, name, passed, detail=""):
        self.results.append({"check": name, "passed": bool(passed), "detail": str(detail)})
        print(f"UI CHECK {'ok  ' if passed else 'FAIL'} {name}" + (f": {detail}" if detail else ""),
              flush=True)
        return passed

    def write(self):
        failed = [r for r in self.results if not r["passed"]]
        report = {"results": self.results, "figures": self.figures,
                  "blender": bpy.app.version_string,
                  "python": sys.version.split()[0]}
        module("mocap_core").write_text(self.out / "report.json", json.dumps(report, indent=2))
        print(f"UI CHECK: {len(self.results) - len(failed)} passed, {len(failed)} failed",
              flush=True)
        return not failed


def module(name):
    """A module of the installed extension (``addon.runtime`` ...)."""
    return importlib.import_module(f"{ADDON}.{name}")


def view3d():
    """``(window, area, sidebar region)`` of the largest 3D Viewport."""
    window = bpy.context.window_manager.windows[0]
    areas = [a for a in window.screen.areas if a.type == 'VIEW_3D']
    area = max(areas, key=lambda a: a.width * a.height)
    region = next(r for r in area.regions if r.type == 'UI')
    return window, area, region


def override(region_type='UI'):
    """A context override on the 3D Viewport: its sidebar (where the buttons are), or its
    main region."""
    window, area, sidebar = view3d()
    region = sidebar if region_type == 'UI' else next(r for r in area.regions
                                                      if r.type == region_type)
    return bpy.context.temp_override(window=window, area=area, region=region,
                                     screen=window.screen)


def click(name, **properties):
    """Press the add-on's button ``lowcost_mocap.<name>`` in the sidebar, as a click does
    (``INVOKE_DEFAULT``: the operator's invoke; ``True``: its undo step, which an operator
    called from Python leaves out by default)."""
    with override():
        return getattr(bpy.ops.lowcost_mocap, name)('INVOKE_DEFAULT', True, **properties)


def run(name, **properties):
    """Run the operator ``lowcost_mocap.<name>`` without its invoke (no dialog)."""
    with override():
        return getattr(bpy.ops.lowcost_mocap, name)('EXEC_DEFAULT', **properties)


def press(key):
    """Send a key press and release to the window (``--enable-event-simulate``)."""
    window = view3d()[0]
    x, y = window.width // 2, window.height // 2
    window.event_simulate(type=key, value='PRESS', x=x, y=y)
    window.event_simulate(type=key, value='RELEASE', x=x, y=y)


def settings():
    return bpy.context.scene.lowcost_mocap


def screenshot(checks, name, whole=True):
    """The sidebar (and the whole window) as PNGs in ``--out``."""
    window, _, region = view3d()
    top = window.height - (region.y + region.height)
    shot = checks.out / f"{name}.png"
    subprocess.run(["import", "-window", "root", "-crop",
                    f"{region.width}x{region.height}+{region.x}+{top}", "+repage", str(shot)],
                   check=False)
    if whole:
        subprocess.run(["import", "-window", "root", str(checks.out / f"{name}-screen.png")],
                       check=False)
    checks.figures.setdefault("sidebar_width_px", region.width)
    return shot


def scroll_sidebar_to_top():
    with override():
        for _ in range(10):
            bpy.ops.view2d.scroll_up(page=True)


def sidebar_pages(checks, name):
    """Screenshots of the whole sidebar, scrolled a page at a time from the top."""
    scroll_sidebar_to_top()
    yield 0.6
    for page in range(1, SIDEBAR_PAGES + 1):
        screenshot(checks, f"{name}-{page:02d}", whole=page == 1)
        region = view3d()[2]
        top = region.view2d.region_to_view(0, region.height)
        with override():
            bpy.ops.view2d.scroll_down(page=True)
            bpy.ops.view2d.scroll_up(deltay=PAGE_OVERLAP)
        yield 0.6
        region = view3d()[2]
        if region.view2d.region_to_view(0, region.height) == top:
            break


def wait_for(condition, timeout, step=0.25):
    """Yield until ``condition()`` is true or ``timeout`` s have passed."""
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        yield step


def show_sidebar():
    """The 3D Viewport's sidebar open at its default width (the N key) on the Mocap tab (a
    click on the tab)."""
    _, area, region = view3d()
    area.spaces.active.show_region_ui = True
    yield 0.5
    _, area, region = view3d()
    region.active_panel_category = "Mocap"
    yield 0.5


def live_running(runtime):
    return runtime.state.live is not None


def frames_shown(runtime):
    session = runtime.state.live
    return -1 if session is None else session.stats.frames_shown


def start_live(checks, runtime, label):
    started = time.monotonic()
    result = click("live")
    took = time.monotonic() - started
    checks.check(f"{label}: Start Live", result == {'RUNNING_MODAL'} and live_running(runtime),
                 f"{result}, returned in {took * 1000:.0f} ms")
    return took


def sensor_file(path, frames_wanted, take="03_04", seed=5):
    """A sensor CSV of ``frames_wanted`` frames: an embedded take's simulated sensors, played
    again and again (written by the extension's own core)."""
    core = module("mocap_core")
    take_path = next(p for p in core.default_takes() if p.name.startswith(take + "."))
    motion, _ = core.read_take(take_path)
    layout = core.SensorLayout.default()
    frames = core.simulate_readings(motion, layout, seed=seed, fps=60.0)
    repeats = -(-frames_wanted // len(frames))
    import numpy

    frames = numpy.tile(frames, (repeats, 1))[:frames_wanted]
    path.unlink(missing_ok=True)
    core.write_sensor_csv(path, numpy.arange(len(frames)) / 60.0, frames, layout.names)
    return path


def root_travel(action, root="Hips"):
    """``(horizontal spread, height spread)`` m of the root bone's location keys in ``action``
    (the model's armature: its root bone points up, so its location's x and z are the floor's),
    or None without location keys."""
    try:
        _, locations = module("addon.keying").read_keys(action, root, "location", 3)
    except KeyError:
        return None
    spread = locations.max(axis=0) - locations.min(axis=0)
    return float(max(spread[0], spread[2])), float(spread[1])


def check_root_moves(checks, name, action):
    """The check ``name``: ``action`` keys the root bone's location, and it moves."""
    travel = root_travel(action) if action else None
    checks.check(name, travel is not None and max(travel) > 0.01,
                 f"root spread {travel[0]:.2f} m over the floor, {travel[1]:.2f} m in height"
                 if travel else "no location keys")


def root_world(obj, root="Hips"):
    """Where the root bone's head is in the world now (m; the scene evaluated first)."""
    bpy.context.view_layer.update()
    return (obj.matrix_world @ obj.pose.bones[root].matrix).translation.copy()


# --------------------------------------------------------------------------- first run

def first_run(checks, runtime, args):
    """From enabling the extension to a simulated live take on an armature: the Mocap tab,
    Try the Demo, Start Live, Record, Stop Recording (5 clicks), timed."""
    addon_utils.disable(ADDON, default_set=True)
    yield 1.0
    checks.check("disabled: no Mocap settings left", not hasattr(bpy.types.Scene,
                                                                "lowcost_mocap"))
    started = time.monotonic()
    addon_utils.enable(ADDON, default_set=True)  # the tick in Preferences > Add-ons
    runtime = module("addon.runtime")
    yield from show_sidebar()  # the N key, and click 1: the Mocap tab
    yield from wait_for(lambda: runtime.state.loaded_model(runtime.state.bundled_model)
                        is not None, 60, step=0.1)
    loaded = time.monotonic() - started
    checks.figures["enable_to_model_loaded_s"] = round(loaded, 1)
    checks.check("enabled: the pretrained model is loaded", runtime.state.bundled_model and
                 runtime.state.model_status.startswith("pretrained "),
                 f"{runtime.state.model_status}, {loaded:.1f} s after enabling")
    checklist = module("addon.panels").checklist(bpy.context)
    checks.check("enabled: Getting Started ticks the model and the source, not the rig",
                 [done for done, _, _, _ in checklist][:3] == [True, True, False],
                 "; ".join(f"{title}: {detail}" for _, title, detail, _ in checklist))
    yield from sidebar_pages(checks, "first-run-1-enabled")
    checks.check("Try the Demo", click("try_demo") == {'FINISHED'})  # click 2
    obj = settings().rig.armature
    checks.check("the demo's armature is added beside the cube and chosen",
                 obj is not None and obj.name == "MocapDemo" and obj.location.x > 1.0,
                 None if obj is None else
                 f"{obj.name} at {tuple(round(v, 2) for v in obj.location)}")
    yield 0.5
    screenshot(checks, "first-run-2-demo")
    start_live(checks, runtime, "first run")  # click 3
    yield from wait_for(lambda: frames_shown(runtime) > 5, 60, step=0.1)
    first_pose = time.monotonic() - started
    checks.figures["enable_to_first_live_pose_s"] = round(first_pose, 1)
    yield 1.0
    screenshot(checks, "first-run-3-live")
    settings().live.take_dir = str(args.out / "takes")
    checks.check("Record", click("record_start") == {'FINISHED'})  # click 4
    yield FIRST_TAKE_S
    result = click("record_stop")  # click 5
    take = bpy.data.actions.get("Take")
    seconds = time.monotonic() - started
    checks.figures["enable_to_first_take_s"] = round(seconds, 1)
    checks.figures["first_take_clicks"] = 5
    checks.check("from enabling to a simulated live take: 5 clicks, at most 60 s",
                 result == {'FINISHED'} and take is not None and seconds <= 60.0,
                 f"{seconds:.1f} s (model loaded at {loaded:.1f} s, first pose at "
                 f"{first_pose:.1f} s, a {FIRST_TAKE_S:.0f} s take)")
    keys = module("addon.keying").read_rotation_keys(take, "Hips")[0] if take else []
    checks.check("the take is keyed on whole scene frames",
                 len(keys) > 0 and all(float(k).is_integer() for k in keys),
                 f"{len(keys)} keys, frames {keys[0]:.0f}-{keys[-1]:.0f}" if len(keys) else "")
    check_root_moves(checks, "the take keys the root's location: it moves", take)
    yield from sidebar_pages(checks, "first-run-4-recorded")
    yield from back_to_origin(checks, runtime)


def back_to_origin(checks, runtime):
    """Back to Origin during Live: the root's track starts again at the origin (the solver's
    state at once), and the root is drawn near the armature's origin again."""
    obj = settings().rig.armature
    yield 2.0
    before = root_world(obj) - obj.matrix_world.translation
    checks.check("Back to Origin", click("live_back_to_origin") == {'FINISHED'})
    state = runtime.state.live._synthesis.solver.state
    restarted = state.frame == 0 and not state.horizontal.any()
    shown = frames_shown(runtime)
    yield from wait_for(lambda: frames_shown(runtime) > shown, 5, step=0.02)
    after = root_world(obj) - obj.matrix_world.translation
    checks.check("Back to Origin: the root's track starts again at the origin",
                 restarted and live_running(runtime),
                 f"drawn {before.xy.length:.2f} m from the armature's origin before, "
                 f"{after.xy.length:.2f} m at the next pose shown "
                 f"({runtime.state.live._synthesis.solver.state.frame} frames solved since)")


def undo_after_record(checks, runtime):
    """Ctrl+Z after the recording: what came after it is undone, the take stays; undone once
    more the take goes, and redo brings it back. Live goes on throughout."""
    cube = bpy.data.objects["Cube"]
    before = cube.location.x
    cube.location.x += 2.0
    with override('WINDOW'):
        bpy.ops.ed.undo_push(message="Move the cube")
    session = runtime.state.live
    with override('WINDOW'):
        bpy.ops.ed.undo()
    yield 1.0
    cube = bpy.data.objects["Cube"]
    checks.check("Ctrl+Z after Record undoes what came after and keeps the take",
                 "Take" in bpy.data.actions and abs(cube.location.x - before) < 1e-6,
                 f"cube x {cube.location.x:.1f}, actions {sorted(bpy.data.actions.keys())}")
    with override('WINDOW'):
        bpy.ops.ed.undo()
    yield 1.0
    gone = "Take" not in bpy.data.actions
    with override('WINDOW'):
        bpy.ops.ed.redo()
    yield 1.0
    checks.check("Ctrl+Z once more undoes the take itself; redo brings it back",
                 gone and "Take" in bpy.data.actions,
                 f"undone: {'gone' if gone else 'still there'}")
    checks.check("Live goes on through the undo steps",
                 runtime.state.live is session and frames_shown(runtime) > 0,
                 f"{frames_shown(runtime)} frames shown")
    checks.check("Stop Live", click("live_stop") == {'FINISHED'} and not live_running(runtime))
    yield 0.5


def subpanels(checks):
    """The subpanels opened: the strapping picture beside its text, the bone map, training."""
    settings().source.show_strapping = True
    yield 0.5
    previews = module("addon.runtime").state.previews
    names = ["strapping"] + [f"strapping-{n}" for n in range(1, 9)]
    checks.check("the strapping pictures are loaded (the whole, and one beside each sensor)",
                 all(name in previews and previews[name].icon_id != 0 for name in names),
                 f"icons {[previews[name].icon_id for name in names if name in previews]}")
    yield from sidebar_pages(checks, "strapping-guide")
    settings().source.show_strapping = False
    settings().rig.show_bone_map = True
    yield from sidebar_pages(checks, "bone-map")
    settings().rig.show_bone_map = False


# ------------------------------------------------------------------------------- bake

class Redraws:
    """Counts the draws of the 3D Viewport's sidebar and main region while installed."""

    def __init__(self):
        self.times = {'UI': [], 'WINDOW': []}
        self._handles = []

    def install(self):
        for region in self.times:
            self._handles.append(bpy.types.SpaceView3D.draw_handler_add(
                self._drawn, (region,), region, 'POST_PIXEL'))

    def _drawn(self, region):
        self.times[region].append(time.monotonic())

    def remove(self):
        for handle, region in zip(self._handles, self.times):
            bpy.types.SpaceView3D.draw_handler_remove(handle, region)
        self._handles = []

    def summary(self, region, start, stop):
        """``(draws per second, longest gap ms)`` of ``region`` between ``start`` and ``stop``."""
        times = [start] + [t for t in self.times[region] if start <= t <= stop] + [stop]
        gaps = [b - a for a, b in zip(times[:-1], times[1:])]
        return (len(times) - 2) / max(stop - start, 1e-9), 1000.0 * max(gaps)


def tag_viewport():
    """A timer asking the 3D Viewport to redraw (as orbiting the view would), every 0.2 s."""
    view3d()[1].tag_redraw()
    return 0.2


def bake_checks(checks, runtime, args):
    """A 10,000-frame Bake: Blender keeps redrawing (its draws counted while the bake runs,
    against the same seconds with nothing running: software GL on a busy machine draws slowly
    either way), the keys land on whole frames, the scene's range and the armature's action are
    set; a second Bake stopped by Esc keys nothing."""
    bake = settings().bake
    bake.input = 'FILE'
    bake.sensor_file = str(sensor_file(args.out / "bake-10000.csv", BAKE_FRAMES))
    bake.action_name = "Baked10k"
    scene = bpy.context.scene
    redraws = Redraws()
    redraws.install()
    bpy.app.timers.register(tag_viewport)
    idle_from = time.monotonic()
    yield 5.0
    idle_to = started = time.monotonic()
    result = click("bake")
    returned = time.monotonic() - started
    checks.check("Bake starts at once and runs in the background",
                 result == {'RUNNING_MODAL'} and runtime.state.bake is not None,
                 f"{result}, returned in {returned * 1000:.0f} ms")
    yield 1.0
    screenshot(checks, "bake-running")  # the screenshot blocks drawing: not counted
    measured_from = time.monotonic()
    yield from wait_for(lambda: runtime.state.bake is None, 600, step=0.1)
    stopped = time.monotonic()
    bpy.app.timers.unregister(tag_viewport)
    redraws.remove()
    seconds = stopped - started
    idle = {region: redraws.summary(region, idle_from, idle_to) for region in ('UI', 'WINDOW')}
    baking = {region: redraws.summary(region, measured_from, stopped)
              for region in ('UI', 'WINDOW')}
    checks.figures.update(
        bake_10000_s=round(seconds, 1),
        idle_sidebar_draws_per_s=round(idle['UI'][0], 1),
        bake_sidebar_draws_per_s=round(baking['UI'][0], 1),
        bake_sidebar_longest_gap_ms=round(baking['UI'][1]),
        idle_viewport_draws_per_s=round(idle['WINDOW'][0], 1),
        bake_viewport_draws_per_s=round(baking['WINDOW'][0], 1),
        bake_viewport_longest_gap_ms=round(baking['WINDOW'][1]))
    rate, gap = baking['WINDOW']
    checks.check("a 10,000-frame Bake keeps Blender redrawing",
                 rate >= 0.5 * idle['WINDOW'][0] and gap <= max(1000.0, 3 * idle['WINDOW'][1]),
                 f"{seconds:.1f} s; the viewport drew {rate:.1f} times/s (longest gap "
                 f"{gap:.0f} ms), {idle['WINDOW'][0]:.1f}/s with nothing running; the sidebar "
                 f"{baking['UI'][0]:.1f}/s ({idle['UI'][0]:.1f}/s)")
    action = bpy.data.actions.get("Baked10k")
    obj = settings().rig.armature
    keys = module("addon.keying").read_rotation_keys(action, "Hips")[0] if action else []
    fps = scene.render.fps / scene.render.fps_base
    expected = int((BAKE_FRAMES - 1) / 60.0 * fps + 1e-3) + 1
    checks.check("the bake's keys land on whole scene frames, one per frame",
                 len(keys) == expected and all(float(k).is_integer() for k in keys),
                 f"{len(keys)} keys (expected {expected} at {fps:g} fps)")
    checks.check("the scene's frame range is the take's and its action is the armature's",
                 action is not None and (scene.frame_start, scene.frame_end) ==
                 (int(keys[0]), int(keys[-1])) and obj.animation_data.action == action,
                 f"frames {scene.frame_start}-{scene.frame_end}, active action "
                 f"{getattr(obj.animation_data.action, 'name', None)}")
    check_root_moves(checks, "the bake keys the root's location (offline solve): it moves",
                     action)
    yield from sidebar_pages(checks, "bake-done")
    yield from short_bakes(checks, runtime, args)
    bake.sensor_file = str(args.out / "bake-10000.csv")
    bake.action_name = "Cancelled"
    checks.check("a second Bake starts", click("bake") == {'RUNNING_MODAL'})
    yield 1.5
    press('ESC')
    yield from wait_for(lambda: runtime.state.bake is None, 10, step=0.1)
    checks.check("Esc cancels the bake cleanly: nothing keyed, nothing running",
                 runtime.state.bake is None and "Cancelled" not in bpy.data.actions
                 and "cancelled" in runtime.state.bake_status,
                 runtime.state.bake_status)
    scene.frame_start, scene.frame_end = 1, 250
    yield 0.5


def baked(runtime, name, as_live=False, in_place=False):
    """Bake the Bake panel's sensor file as ``name`` with As Live and In Place set; yields
    until it ends -> the action (None if it failed)."""
    bake = settings().bake
    bake.action_name, bake.as_live = name, as_live
    settings().rig.in_place = in_place
    click("bake")
    yield from wait_for(lambda: runtime.state.bake is None, 600, step=0.1)
    bake.as_live, settings().rig.in_place = False, False
    return bpy.data.actions.get(name)


def short_bakes(checks, runtime, args):
    """One short take baked three ways: offline (the default), As Live, and In Place."""
    settings().bake.sensor_file = str(sensor_file(args.out / "bake-1200.csv", 1200,
                                                  take="02_01"))
    offline = yield from baked(runtime, "Offline1200")
    as_live = yield from baked(runtime, "AsLive1200", as_live=True)
    still = yield from baked(runtime, "InPlace1200", in_place=True)
    keying = module("addon.keying")
    if offline is None or as_live is None or still is None:
        checks.check("bake offline, As Live and In Place", False, runtime.state.bake_status)
        return
    import numpy

    angles = []
    for bone in ("LeftUpLeg", "RightForeArm", "Spine"):
        a = keying.read_rotation_keys(offline, bone)[1]
        b = keying.read_rotation_keys(as_live, bone)[1]
        dots = numpy.abs((a * b).sum(axis=1)).clip(0.0, 1.0)
        angles.append(float(numpy.degrees(2.0 * numpy.arccos(dots)).mean()))
    moved, live_moved = root_travel(offline), root_travel(as_live)
    checks.check("Bake As Live differs from the offline solve; the root moves in both",
                 min(angles) > 0.1 and min(max(moved), max(live_moved)) > 0.01,
                 f"mean angle between them {', '.join(f'{a:.1f}' for a in angles)} deg "
                 f"(LeftUpLeg, RightForeArm, Spine); root spread over the floor "
                 f"{moved[0]:.2f} m offline, {live_moved[0]:.2f} m As Live")
    spread = root_travel(still)
    checks.check("Bake In Place: the root stays over the origin, its height still moves",
                 spread is not None and spread[0] < 1e-4 and spread[1] > 0.005,
                 f"spread {spread[0]:.5f} m over the floor, {spread[1]:.2f} m in height"
                 if spread else "no location keys")
    yield from sidebar_pages(checks, "bake-as-live")


# ------------------------------------------------------------------------ calibration

def calibration_run(runtime):
    return runtime.state.calibration


def calibration_step(runtime, kind, number):
    """True once the calibration under way has reached the step ``kind`` of pose ``number``."""
    run = calibration_run(runtime)
    step = None if run is None or run.finished else run.step
    return step is not None and (step.kind, step.number) == (kind, number)


def calibration_steps(checks, runtime, args):
    """Calibrate a Simulated source whose sensors are all turned 90 deg about the limbs (the
    countdown's screenshots, the report), Live afterwards using the mounts; then one with the
    forearm remotes swapped."""
    source = settings().source
    source.kind, source.strapping = 'SIMULATED', 'TURNED_90'
    started = time.monotonic()
    result = click("calibrate")
    checks.check("calibrate: starts a countdown, polled by a timer",
                 result == {'FINISHED'} and not calibration_run(runtime).finished,
                 f"{result}, returned in {(time.monotonic() - started) * 1000:.0f} ms")
    for kind, number, name in (("ready", 1, "calibration-ready"), ("hold", 2, "calibration-hold"),
                               ("move", 4, "calibration-move")):
        yield from wait_for(lambda: calibration_step(runtime, kind, number), 60, step=0.05)
        checks.check(f"calibrate: the countdown reaches {kind} {number}",
                     calibration_step(runtime, kind, number), calibration_run(runtime).state)
        screenshot(checks, name, whole=False)
    yield from wait_for(lambda: calibration_run(runtime).finished, 60)
    run = calibration_run(runtime)
    checks.figures["calibration_s"] = round(time.monotonic() - started, 1)
    done = run.state == "done"
    checks.check("calibrate: every sensor found turned 90 deg about its limb",
                 done and all(abs(abs(fit.turn_deg) - 90.0) < 3.0 for fit in run.result.fits),
                 "; ".join(f"{fit.name} {fit.turn_deg:+.1f} deg" for fit in run.result.fits)
                 if done else run.error)
    rows = settings().source.sensors
    checks.check("calibrate: the sensor rows keep the mounts",
                 all(row.mount_key == "simulated TURNED_90" for row in rows),
                 sorted({row.mount_key for row in rows}))
    yield from sidebar_pages(checks, "calibration-done")
    start_live(checks, runtime, "calibrated simulated")
    session = runtime.state.live
    mounting = session.mounting if session is not None else None
    checks.check("Live after calibrating uses the mounts",
                 mounting is not None and mounting.origin == "the calibration"
                 and len(mounting.mounts or ()) == len(rows),
                 None if mounting is None else mounting.origin)
    yield from wait_for(lambda: frames_shown(runtime) > 10, 60)
    if live_running(runtime):
        click("live_stop")
    yield 0.5
    yield from swapped_calibration(checks, runtime, args)
    settings().source.strapping = 'MODEL'


def swapped_layout(runtime, path):
    """A layout file of the model's sensors with the two forearm remotes on each other's arm."""
    core = module("mocap_core")
    layout = runtime.state.loaded_model(runtime.state.bundled_model).layout
    specs = {spec.name: spec for spec in layout.sensors}
    left, right = specs["left_forearm"], specs["right_forearm"]
    spec = type(left)
    specs["left_forearm"] = spec(left.name, right.bone, right.offset, right.rotation,
                                 right.device)
    specs["right_forearm"] = spec(right.name, left.bone, left.offset, left.rotation, left.device)
    path.unlink(missing_ok=True)
    core.SensorLayout(specs[name] for name in layout.names).save(path)
    return path


def swapped_calibration(checks, runtime, args):
    """Calibrate a Simulated source strapped as a layout file with the forearm remotes
    exchanged: the report names both as swapped."""
    source = settings().source
    source.strapping = 'LAYOUT'
    source.strapping_file = str(swapped_layout(runtime, args.out / "swapped-forearms.json"))
    checks.check("calibrate (forearms swapped): starts", click("calibrate") == {'FINISHED'})
    yield 1.0
    yield from wait_for(lambda: calibration_run(runtime).finished, 60)
    run = calibration_run(runtime)
    warnings = run.result.warnings if run.state == "done" else [run.error]
    checks.check("calibrate (forearms swapped): both named as swapped",
                 any(w.startswith("swapped: left_forearm and right_forearm") for w in warnings),
                 warnings[0] if warnings else "no warning")
    yield from sidebar_pages(checks, "calibration-swapped")


# ----------------------------------------------------------------------- live, file load

def live_checks(checks, runtime, args):
    """Live from a long sensor file: a rename, undo and redo, deleting the armature; a take
    recorded to the end of a replay; a file load during Live."""
    source = settings().source
    source.kind = 'FILE'
    source.sensor_file = str(sensor_file(args.out / "replay-long.csv", 3600))
    start_live(checks, runtime, "long replay")
    yield from wait_for(lambda: frames_shown(runtime) > 10, 30)
    yield from sidebar_pages(checks, "live-running")
    session = runtime.state.live
    before = frames_shown(runtime)
    settings().rig.armature.name = "Renamed Rig"
    yield 1.0
    checks.check("renaming the armature during Live: Live keeps driving it",
                 runtime.state.live is session and frames_shown(runtime) > before
                 and session.rig.name == "Renamed Rig",
                 f"frames {before} -> {frames_shown(runtime)}")
    for action in ("undo", "redo"):
        if action == "undo":
            bpy.data.objects["Cube"].location.x += 1.0
            with override('WINDOW'):
                bpy.ops.ed.undo_push(message="move the cube")
        before = frames_shown(runtime)
        with override('WINDOW'):
            result = getattr(bpy.ops.ed, action)()
        yield 1.5
        checks.check(f"{action} during Live: Live keeps driving the armature",
                     result == {'FINISHED'} and runtime.state.live is session
                     and frames_shown(runtime) > before,
                     f"{result}, frames {before} -> {frames_shown(runtime)}")
    armature = settings().rig.armature
    with bpy.context.temp_override(selected_objects=[armature], active_object=armature,
                                   object=armature):
        bpy.ops.object.delete()
    yield 1.0
    ended = runtime.state.ended
    checks.check("deleting the armature stops Live with a message",
                 not live_running(runtime) and ended is not None
                 and "was deleted" in ended.message, None if ended is None else ended.message)
    checks.check("Add Model Armature", click("create_armature") == {'FINISHED'})
    source = settings().source
    source.sensor_file = str(sensor_file(args.out / "replay-short.csv", 300, take="02_01"))
    live = settings().live
    live.take_name = "Walk"
    start_live(checks, runtime, "usable after the deletion")
    yield 0.5
    checks.check("Record to the end of the replay", click("record_start") == {'FINISHED'})
    live.take_name = "Renamed"
    yield from wait_for(lambda: not live_running(runtime), 60)
    ended = runtime.state.ended
    checks.check("the end of the replay is an ended state with the take keyed",
                 ended is not None and ended.ended and "recorded action 'Walk'" in ended.message
                 and "Walk" in bpy.data.actions and "Renamed" not in bpy.data.actions,
                 None if ended is None else ended.message)
    yield from sidebar_pages(checks, "live-ended")
    blend = args.out / "check.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    start_live(checks, runtime, "usable after the end")
    yield 1.0
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    yield 1.0
    ended = runtime.state.ended
    checks.check("opening a file during Live ends it, the new file's panel says so",
                 not live_running(runtime) and ended is not None
                 and ended.message.startswith("another file was opened"),
                 None if ended is None else ended.message)
    yield from show_sidebar()
    checks.check("after the file load: the model is there again",
                 runtime.state.model_status.startswith("pretrained "),
                 runtime.state.model_status)
    start_live(checks, runtime, "usable after the file load")
    yield 1.0
    checks.check("after the file load: frames shown", frames_shown(runtime) > 0,
                 frames_shown(runtime))
    checks.check("Stop Live", click("live_stop") == {'FINISHED'} and not live_running(runtime))
    yield 0.5


def wii_checks(checks, runtime):
    """Wii Remotes: none here; the setup steps are a short status and a copy button."""
    settings().source.kind = 'WII'
    result = click("devices_scan")
    yield from wait_for(lambda: not runtime.state.scanning, 10)
    message = runtime.state.scan_message
    checks.check("Scan without remotes explains why", result == {'FINISHED'} and bool(message),
                 message.splitlines()[0] if message else "")
    run("copy_text", text=message)
    checks.check("Copy Setup Steps fills the clipboard",
                 bpy.context.window_manager.clipboard == message,
                 f"{len(bpy.context.window_manager.clipboard)} characters")
    yield from sidebar_pages(checks, "source-wii")
    settings().source.kind = 'SIMULATED'


# ------------------------------------------------------------------------------ training

def autosave_files():
    """``{path: modification time}`` of the autosave files where Blender writes them (its
    temporary folder: the preferences' or the system's)."""
    folders = {tempfile.gettempdir(), os.path.dirname(bpy.app.tempdir.rstrip(os.sep)),
               bpy.context.preferences.filepaths.temporary_directory}
    paths = [path for folder in folders if folder
             for path in glob.glob(os.path.join(folder, "*autosave*.blend"))]
    return {path: os.path.getmtime(path) for path in paths}


def train_from_panel(checks, runtime, args, method, params):
    """Train ``method`` from the Model panel (its fields set to ``params``) on 4 short embedded
    takes; yields until it ends, with a screenshot of its progress once it names an epoch (a
    ``guided``) -> the job."""
    model = settings().model
    takes = args.out / "training-takes"
    shutil.rmtree(takes, ignore_errors=True)
    takes.mkdir(parents=True)
    for path in sorted(module("mocap_core").default_takes(), key=lambda p: p.stat().st_size)[:4]:
        shutil.copy(path, takes / path.name)
    model.train_input, model.method, model.show_training = str(takes), method, True
    fields = getattr(model.train_params, method)
    for name, value in params.items():
        setattr(fields, name, value)
    started = time.monotonic()
    output = args.out / f"{method}.npz"
    output.unlink(missing_ok=True)
    result = run("train_model", filepath=str(output))
    job = runtime.state.training
    checks.check(f"train {method}: starts in the background, polled by a timer",
                 result == {'FINISHED'} and job is not None)
    epochs = []
    while runtime.state.training is not None and time.monotonic() - started < 900:
        if "epoch" in runtime.state.model_status and not epochs:
            epochs.append(runtime.state.model_status)
            yield from sidebar_pages(checks, f"train-{method}-progress")
        yield 0.2
    checks.figures[f"train_{method}_4_takes_s"] = round(time.monotonic() - started, 1)
    checks.check(f"train {method}: the model is written and loaded",
                 model.filepath == str(output) and job.process.returncode == 0
                 and runtime.state.model_status.startswith(f"{method} model"),
                 runtime.state.model_status)
    return job, epochs


class Tee:
    """Stands in for ``sys.stderr``: writes go on to it and are kept (the training children's
    text comes this way to Blender's console)."""

    def __init__(self, stream):
        self.stream, self.lines = stream, []

    def write(self, text):
        self.lines.append(text)
        return self.stream.write(text)

    def flush(self):
        self.stream.flush()


def training_checks(checks, runtime, args):
    """Training from the Model panel: a short lle; a small guided (its progress per epoch and
    its elapsed time), neither writing a traceback or joblib's cores warning to the console;
    Train Default Model: its expected time (the dialog), Blender's autosave while it trains,
    Cancel."""
    console, sys.stderr = sys.stderr, Tee(sys.stderr)
    try:
        yield from trainings(checks, runtime, args)
    finally:
        written, sys.stderr = "".join(sys.stderr.lines), console
    checks.check("the trainings and the cancel write no traceback and no cores warning to the "
                 "console", "Traceback" not in written and "physical cores" not in written
                 and "Signal" not in written, written.strip()[-300:] or "nothing")


def trainings(checks, runtime, args):
    """The trainings of :func:`training_checks`."""
    yield from train_from_panel(checks, runtime, args, 'lle', {})
    job, epochs = yield from train_from_panel(
        checks, runtime, args, 'guided', {"members": 1, "hidden": 32, "epochs": 3})
    checks.check("the training's progress names its epochs and its elapsed time",
                 bool(epochs) and job.elapsed_s > 0, epochs[0] if epochs else "no epoch seen")
    model = settings().model
    model.filepath = ""  # back to the pretrained model
    prefs = bpy.context.preferences.filepaths
    prefs.use_auto_save_temporary_files, prefs.auto_save_time = True, AUTOSAVE_MINUTES
    bpy.data.objects["Cube"].location.z += 0.1  # something to save
    before = autosave_files()
    model.default_output = str(args.out / "retrained.npz")
    result = click("train_default_model")  # its dialog: how long it takes here
    yield 2.0
    estimate = runtime.state.training_estimate_s
    checks.figures["train_default_expected_s"] = None if estimate is None else round(estimate)
    screenshot(checks, "train-default-dialog")
    press('RET')  # OK
    yield from wait_for(lambda: runtime.state.training is not None, 5)
    if runtime.state.training is None:  # the key missed the dialog: close it, start it so
        press('ESC')
        yield 0.5
        run("train_default_model")
        checks.figures["train_default_dialog_confirmed_by"] = "EXEC_DEFAULT after Esc"
    job = runtime.state.training
    checks.check("Train Default Model says how long it takes before it starts",
                 result == {'RUNNING_MODAL'} and estimate is not None and job is not None,
                 f"{result}, about {estimate:.0f} s here" if estimate else result)
    started = time.monotonic()
    yield 3.0
    yield from sidebar_pages(checks, "train-default-progress")
    yield from wait_for(lambda: job.finished or set(autosave_files()) - set(before) or any(
        autosave_files().get(path, 0) > stamp for path, stamp in before.items()),
        AUTOSAVE_WAIT_S, step=1.0)
    after = autosave_files()
    saved = [path for path, stamp in after.items() if before.get(path, 0) < stamp]
    checks.figures["autosave_after_s"] = round(time.monotonic() - started)
    checks.check("Blender autosaves while a training runs", bool(saved) and not job.finished,
                 f"{saved[0]} while {runtime.state.model_status}" if saved
                 else f"no autosave file in {sorted(after)}")
    checks.check("Cancel Training", run("train_cancel") == {'FINISHED'})
    yield 1.0
    checks.check("the cancelled child is gone and the add-on says so",
                 runtime.state.training is None and job.process.returncode == 130
                 and runtime.state.model_status == "training cancelled",
                 f"exit status {job.process.returncode}, {runtime.state.model_status}")


#: The parts of the check, in order.
SECTIONS = ["first-run", "subpanels", "bake", "calibration", "live", "wii", "training"]


def steps(checks, args):
    """The whole check (the parts ``--only`` names), as a generator of waits (s) driven by a
    timer."""
    runtime = module("addon.runtime")
    bpy.ops.wm.read_homefile()  # the default scene (the cube), and the splash screen closed
    yield 1.0
    checks.check("extension enabled", ADDON in {a.module for a in bpy.context.preferences.addons})
    import numpy
    import sklearn

    checks.check("scikit-learn comes from the extension's wheels",
                 "extensions" in sklearn.__file__,
                 f"scikit-learn {sklearn.__version__} from {sklearn.__file__}; Blender's numpy "
                 f"{numpy.__version__}")
    if "first-run" in args.only:
        yield from first_run(checks, runtime, args)
        runtime = module("addon.runtime")  # enabled again: the modules were reloaded
        yield from undo_after_record(checks, runtime)
    else:
        yield from show_sidebar()
        yield from wait_for(lambda: runtime.state.loaded_model(runtime.state.bundled_model)
                            is not None, 60)
        checks.check("Try the Demo", click("try_demo") == {'FINISHED'})
    parts = {"subpanels": lambda: subpanels(checks),
             "bake": lambda: bake_checks(checks, runtime, args),
             "calibration": lambda: calibration_steps(checks, runtime, args),
             "live": lambda: live_checks(checks, runtime, args),
             "wii": lambda: wii_checks(checks, runtime),
             "training": lambda: training_checks(checks, runtime, args)}
    for name in SECTIONS[1:]:
        if name in args.only:
            yield from parts[name]()


def main():
    args = parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    checks = Checks(args.out)
    driver = steps(checks, args)

    def advance():
        try:
            return next(driver)
        except StopIteration:
            status = 0 if checks.write() else 1
        except Exception:  # a broken check script is a failed check, never a hang
            traceback.print_exc()
            checks.check("the check script ran to its end", False)
            checks.write()
            status = 1
        sys.stdout.flush()
        os._exit(status)

    bpy.app.timers.register(advance, first_interval=2.0, persistent=True)


main()

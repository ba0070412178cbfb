"""Drive the installed extension in a real Blender window, as a user would, and check it.

Trains ``lle``, ``pca`` and the default method from the Model panel's operators (each in a child
process; the wall times are printed) and cancels a training; runs Live on
a Simulated and a Sensor File source through undo, redo, deleting the armature, recording, the
end of the replay and a file load, checking after each that the add-on is still usable;
calibrates a Simulated source strapped 90 degrees off (the countdown, the report rows, Live
afterwards using the mounts) and shows the Recommended Strapping; scans for Wii Remotes (none
here) and copies the setup steps; takes screenshots of the Mocap sidebar at its default width,
page by page. After ``make demo`` (its database and sensor file are the
inputs), from the repository (``BLENDER_USER_RESOURCES`` set to a scratch folder keeps your own
preferences apart; in a chroot give the paths as it sees them)::

    .venv/bin/python scripts/build_extension.py --platform linux-x64
    blender --command extension install-file -r user_default -e \
        out/extension/lowcost_mocap-0.1.0-linux_x64.zip
    xvfb-run -a -s "-screen 0 1280x720x24" blender --python scripts/blender_ui_check.py -- \
        --out out/ui-check

It needs a window with an event loop (Xvfb: ``xvfb-run``) and imagemagick's ``import`` (screenshots
of the X display: Blender's own screenshot is black under software GL). Prints one line per
check, writes ``report.json`` and the screenshots to ``--out``, and exits with status 1 if a
check failed.
"""

import argparse
import importlib
import json
import os
import resource
import subprocess
import sys
import time
import traceback
from pathlib import Path

import bpy

ADDON = "bl_ext.user_default.lowcost_mocap"
#: A long embedded take (its simulation takes about a second: Live must not wait for it).
SIMULATED_TAKE = "mocap_core/data/cmu/02_03.bvh.xz"
#: At most this many pages of the sidebar per screenshot series (the series stops at the
#: bottom); each page overlaps the one before by a scroll up of this many steps.
SIDEBAR_PAGES = 10
PAGE_OVERLAP = 40


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    parser = argparse.ArgumentParser(prog="blender_ui_check.py")
    repo = Path(__file__).resolve().parents[1]
    parser.add_argument("--out", type=Path, default=repo / "out" / "ui-check",
                        help="where the screenshots and report.json go")
    parser.add_argument("--repo", type=Path, default=repo, help="the repository (its out/ "
                        "holds the demo's inputs)")
    parser.add_argument("--reuse-models", action="store_true",
                        help="load the models a previous run trained instead of training")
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
                  "blender": bpy.app.version_string}
        module("mocap_core").write_text(self.out / "report.json",
                                               json.dumps(report, indent=2))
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


def override(region_type='WINDOW'):
    """A context override on the 3D Viewport (its main region, or the sidebar)."""
    window, area, sidebar = view3d()
    region = sidebar if region_type == 'UI' else next(r for r in area.regions
                                                      if r.type == region_type)
    return bpy.context.temp_override(window=window, area=area, region=region,
                                     screen=window.screen)


def mocap(name, *args, **kwargs):
    """Run the add-on operator ``mocap.<name>`` in the 3D Viewport."""
    with override():
        return getattr(bpy.ops.mocap, name)(*args, **kwargs)


def settings():
    return bpy.context.scene.lowcost_mocap


def screenshot(checks, name):
    """The sidebar (and the whole screen) as PNGs in ``--out``."""
    window, _, region = view3d()
    top = window.height - (region.y + region.height)
    shot = checks.out / f"{name}.png"
    subprocess.run(["import", "-window", "root", "-crop",
                    f"{region.width}x{region.height}+{region.x}+{top}", "+repage", str(shot)],
                   check=False)
    subprocess.run(["import", "-window", "root", str(checks.out / f"{name}-screen.png")],
                   check=False)
    checks.figures.setdefault("sidebar_width_px", region.width)
    return shot


def sidebar_pages(checks, name):
    """Screenshots of the whole sidebar, scrolled a page at a time from the top."""
    with override('UI'):
        for _ in range(8):
            bpy.ops.view2d.scroll_up(page=True)
    yield 0.6
    for page in range(1, SIDEBAR_PAGES + 1):
        screenshot(checks, f"{name}-{page:02d}")
        region = view3d()[2]
        top = region.view2d.region_to_view(0, region.height)
        with override('UI'):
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
    """The 3D Viewport's sidebar open on the Mocap tab, at its default width (the default
    layout: ``screen.screen_full_area`` from a timer crashes Blender 4.3)."""
    _, area, region = view3d()
    area.spaces.active.show_region_ui = True
    yield 0.5
    _, area, region = view3d()
    region.active_panel_category = "Mocap"
    yield 0.5


#: How long a training may take before its check fails, s: Debian's Blender 4.3, whose numpy
#: uses the reference BLAS, took 25 minutes (23.5 of CPU) to train the default (``guided``) on
#: the 89 embedded takes (README, "Checked in a real Blender").
TRAINING_TIMEOUT_S = 2700


def children_cpu_s():
    """CPU time (user + system, s) of this process's ended children so far (the training
    child; the screenshots' ``import`` add a little)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def train(checks, runtime, method, output):
    """Train ``method`` from the Model panel's Train button (the file browser's result given);
    the wall time from the click to the model loaded is printed."""
    model = settings().model
    started, cpu_before = time.monotonic(), children_cpu_s()
    if method != "default":
        model.method = method
    if method == "default":
        model.default_output = str(output)
        result = mocap("train_default_model")
    else:
        result = mocap("train_model", 'EXEC_DEFAULT', filepath=str(output))
    checks.check(f"train {method}: starts in the background", result == {'RUNNING_MODAL'}, result)
    child = runtime.state.training.process
    yield 1.0
    if method == "default":
        yield from sidebar_pages(checks, "model-training")
    yield from wait_for(lambda: runtime.state.training is None, TRAINING_TIMEOUT_S)
    seconds = checks.figures[f"train_{method}_s"] = round(time.monotonic() - started, 1)
    cpu = checks.figures[f"train_{method}_child_cpu_s"] = round(children_cpu_s() - cpu_before, 1)
    package = runtime.state.model(str(output)) if output.exists() else None
    checks.check(f"train {method}: model written and loaded in a child process",
                 package is not None and model.filepath == str(output)
                 and not runtime.state.model_status.startswith("training failed")
                 and child.returncode == 0,
                 f"{runtime.state.model_status}; wall time {seconds} s; child process "
                 f"{child.pid} exit status {child.returncode}, {cpu} s of CPU")


def cancel_training(checks, runtime, output):
    """Start Train Default Model, press Cancel Training: the child process ends, the model
    file stays as it was."""
    before = output.read_bytes()
    settings().model.default_output = str(output)
    mocap("train_default_model")
    child = runtime.state.training.process
    yield from wait_for(lambda: runtime.state.training.takes[0] >= 3, 60)
    result = mocap("train_cancel")
    yield 1.0
    running = Path(f"/proc/{child.pid}").exists()
    checks.check("Cancel Training stops the child process and keeps the model file",
                 result == {'FINISHED'} and runtime.state.training is None
                 and child.returncode is not None and not running
                 and output.read_bytes() == before and not list(output.parent.glob("*.part")),
                 f"{runtime.state.model_status}; child {child.pid} exit status "
                 f"{child.returncode}, {'still running' if running else 'gone'}")


def long_sensor_file(csv_path, output, repeats=30):
    """A sensor CSV of ``csv_path`` played ``repeats`` times in a row (the embedded takes last
    a few seconds; undo and redo need a replay that is still running)."""
    sensorfile = module("mocap_core")
    recording = sensorfile.read_sensor_csv(csv_path)
    period = float(recording.times[1] - recording.times[0])
    n = len(recording.times)
    times = [k * period for k in range(n * repeats)]
    frames = [recording.frames[k % n] for k in range(n * repeats)]
    output.unlink(missing_ok=True)
    sensorfile.write_sensor_csv(output, times, frames, recording.sensor_names)
    return output


def live_running(runtime):
    return runtime.state.live is not None


def start_live(checks, runtime, label):
    started = time.monotonic()
    result = mocap("live")
    took = time.monotonic() - started
    checks.check(f"{label}: Start Live", result == {'RUNNING_MODAL'} and live_running(runtime),
                 f"{result}, returned in {took * 1000:.0f} ms")
    return took


def frames_shown(runtime):
    session = runtime.state.live
    return -1 if session is None else session.stats.frames_shown


def calibration_run(runtime):
    return runtime.state.calibration


def calibration_step(runtime, kind, number):
    """True once the calibration under way has reached the step ``kind`` of pose ``number``."""
    run = calibration_run(runtime)
    step = None if run is None or run.finished else run.step
    return step is not None and (step.kind, step.number) == (kind, number)


def calibration_steps(checks, runtime, args):
    """Calibrate a Simulated source whose sensors are all turned 90 deg about the limbs, with
    screenshots of the Source panel during the countdown and after; Live afterwards uses the
    mounts; the Recommended Strapping opened."""
    source = settings().source
    source.kind = 'SIMULATED'
    source.bvh_file = str(args.repo / SIMULATED_TAKE)
    source.strapping = 'TURNED_90'
    started = time.monotonic()
    result = mocap("calibrate")
    checks.check("calibrate: starts a countdown, the interface stays responsive",
                 result == {'RUNNING_MODAL'} and not calibration_run(runtime).finished,
                 f"{result}, returned in {(time.monotonic() - started) * 1000:.0f} ms")
    yield from wait_for(lambda: calibration_step(runtime, "ready", 1), 30)
    yield from sidebar_pages(checks, "calibration-ready")
    for kind, number, name in (("hold", 2, "calibration-hold"), ("move", 4, "calibration-move")):
        yield from wait_for(lambda: calibration_step(runtime, kind, number), 30, step=0.05)
        checks.check(f"calibrate: the countdown reaches {kind} {number}",
                     calibration_step(runtime, kind, number),
                     calibration_run(runtime).state)
        yield from sidebar_pages(checks, name)
    yield from wait_for(lambda: calibration_run(runtime).finished, 30)
    run = calibration_run(runtime)
    checks.figures["calibration_s"] = round(time.monotonic() - started, 1)
    done = run.state == "done"
    checks.check("calibrate: every sensor found turned 90 deg about its limb",
                 done and all(abs(abs(fit.turn_deg) - 90.0) < 3.0 for fit in run.result.fits),
                 "; ".join(f"{fit.name} {fit.turn_deg:+.1f} deg, residual "
                           f"{fit.residual_deg:.1f}" for fit in run.result.fits)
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
                 None if mounting is None else f"{mounting.origin}: {mounting.mounts}")
    yield from wait_for(lambda: frames_shown(runtime) > 10, 30)
    yield from sidebar_pages(checks, "calibration-live")
    if live_running(runtime):
        mocap("live_stop")
    yield 0.5
    yield from swapped_calibration(checks, runtime, args)
    settings().source.show_strapping = True
    yield from sidebar_pages(checks, "strapping")
    settings().source.show_strapping = False
    settings().source.strapping = 'MODEL'


def swapped_layout(runtime, path):
    """A layout file of the model's sensors with the two forearm remotes on each other's arm."""
    sensors = module("mocap_core")
    layout = runtime.state.model(settings().model.filepath).layout
    specs = {spec.name: spec for spec in layout.sensors}
    left, right = specs["left_forearm"], specs["right_forearm"]
    specs["left_forearm"] = sensors.SensorSpec(left.name, right.bone, right.offset,
                                               right.rotation, right.device)
    specs["right_forearm"] = sensors.SensorSpec(right.name, left.bone, left.offset,
                                                left.rotation, left.device)
    path.unlink(missing_ok=True)
    sensors.SensorLayout(specs[name] for name in layout.names).save(path)
    return path


def swapped_calibration(checks, runtime, args):
    """Calibrate a Simulated source strapped as a layout file with the forearm remotes
    exchanged: the report names both as swapped (screenshots of its rows and warnings)."""
    source = settings().source
    source.strapping = 'LAYOUT'
    source.strapping_file = str(swapped_layout(runtime, args.out / "swapped-forearms.json"))
    checks.check("calibrate (forearms swapped): starts", mocap("calibrate") == {'RUNNING_MODAL'})
    yield 1.0
    yield from wait_for(lambda: calibration_run(runtime).finished, 60)
    run = calibration_run(runtime)
    warnings = run.result.warnings if run.state == "done" else [run.error]
    checks.check("calibrate (forearms swapped): both named as swapped",
                 any(w.startswith("swapped: left_forearm and right_forearm") for w in warnings),
                 warnings[0] if warnings else "no warning")
    yield from sidebar_pages(checks, "calibration-swapped")


def steps(checks, args):
    """The whole check, as a generator of waits (s) driven by a timer."""
    runtime = module("addon.runtime")
    bpy.ops.wm.read_homefile()  # the default scene, and the splash screen closed
    yield 1.0
    checks.check("extension enabled", ADDON in {a.module for a in bpy.context.preferences.addons})
    import sklearn
    checks.check("scikit-learn comes from the extension's wheels",
                 "extensions" in sklearn.__file__, f"{sklearn.__version__} {sklearn.__file__}")
    yield from show_sidebar()
    out = args.out
    model = settings().model
    model.train_input = str(args.repo / "out" / "demo_database.npz")
    for method in ("lle", "pca", "default"):
        if args.reuse_models:
            model.filepath = str(out / f"{method}.npz")
            checks.check(f"reuse {method}", mocap("load_model") == {'FINISHED'},
                         runtime.state.model_status)
        else:
            yield from train(checks, runtime, method, out / f"{method}.npz")
    yield from cancel_training(checks, runtime, out / "default.npz")

    # The model's own skeleton, selected and active (an undo step after it, as a click makes)
    with override():
        result = bpy.ops.mocap.create_armature('INVOKE_DEFAULT')
        bpy.ops.ed.undo_push(message="Add Model Armature")
    obj = bpy.context.view_layer.objects.active
    checks.check("Add Model Armature selects and activates it",
                 result == {'FINISHED'} and obj is not None and obj.type == 'ARMATURE'
                 and obj.select_get() and settings().rig.armature == obj,
                 getattr(obj, "name", None))
    yield from sidebar_pages(checks, "rig")

    # Live from a simulated take (embedded takes are short: it ends by itself)
    source = settings().source
    source.kind = 'SIMULATED'
    source.bvh_file = str(args.repo / SIMULATED_TAKE)
    took = start_live(checks, runtime, "simulated")
    checks.figures["simulated_start_ms"] = round(took * 1000)
    checks.check("simulated: Start Live does not wait for the simulation", took < 0.5,
                 f"{took * 1000:.0f} ms")
    yield 0.3
    yield from sidebar_pages(checks, "live-preparing")
    yield from wait_for(lambda: not live_running(runtime), 30)
    ended = runtime.state.ended
    checks.check("simulated: frames shown, then an ended state",
                 ended is not None and ended.ended and ended.stats.frames_shown > 0,
                 None if ended is None else f"{ended.message}, {ended.stats.frames_shown} shown")

    yield from calibration_steps(checks, runtime, args)

    # Live from a long sensor file: undo, redo, delete the armature
    source.kind = 'FILE'
    source.sensor_file = str(long_sensor_file(args.repo / "out" / "demo_sensors.csv",
                                              out / "long.csv"))
    start_live(checks, runtime, "long replay")
    yield from wait_for(lambda: frames_shown(runtime) > 10, 30)
    checks.check("long replay: frames shown", frames_shown(runtime) > 10, frames_shown(runtime))
    yield from sidebar_pages(checks, "live-running")
    cube = bpy.data.objects.get("Cube")
    session = runtime.state.live
    before = frames_shown(runtime)
    settings().rig.armature.name = "Renamed Rig"
    yield 1.0
    checks.check("renaming the armature during Live: Live keeps driving it",
                 runtime.state.live is session and frames_shown(runtime) > before
                 and session.rig.name == "Renamed Rig", f"frames {before} -> {frames_shown(runtime)}")
    for action in ("undo", "redo"):
        if action == "undo":
            cube.location.x += 1.0
            with override():
                bpy.ops.ed.undo_push(message="move the cube")
        before = frames_shown(runtime)
        with override():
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
                 not live_running(runtime) and ended is not None and "was deleted" in ended.message,
                 None if ended is None else ended.message)
    yield from sidebar_pages(checks, "live-deleted")

    # Live from the demo's sensor file: record, rename the take, the replay ends
    with override():
        bpy.ops.mocap.create_armature('INVOKE_DEFAULT')
    source = settings().source  # undo replaced the scene's data: never keep it across one
    source.kind = 'FILE'
    source.sensor_file = str(args.repo / "out" / "demo_sensors.csv")
    live = settings().live
    live.take_dir = str(out / "takes")
    live.take_name = "Walk"
    start_live(checks, runtime, "usable after the deletion")
    yield 0.5
    checks.check("Record", mocap("record_start") == {'FINISHED'})
    yield 0.5
    live.take_name = "Renamed"
    yield from sidebar_pages(checks, "live-recording")
    recorder_ticks = runtime.state.live.stats.tick_max_ms if live_running(runtime) else None
    checks.figures["tick_max_ms_while_recording"] = recorder_ticks
    yield from wait_for(lambda: not live_running(runtime), 30)
    ended = runtime.state.ended
    takes = sorted(p.name for p in (out / "takes").glob("*.csv"))
    checks.check("the end of the replay is an ended state with the take keyed",
                 ended is not None and ended.ended and "recorded action 'Walk'" in ended.message
                 and "Walk" in bpy.data.actions and "Renamed" not in bpy.data.actions
                 and any(name.startswith("Walk-") for name in takes),
                 f"{None if ended is None else ended.message}; CSVs {takes}")
    yield from sidebar_pages(checks, "live-ended")

    # A file load during Live
    start_live(checks, runtime, "usable after the end")
    yield 1.0
    bpy.ops.wm.open_mainfile(filepath=str(args.repo / "out" / "demo.blend"))
    yield 1.0
    ended = runtime.state.ended
    checks.check("opening a file during Live ends it",
                 not live_running(runtime) and ended is not None
                 and ended.message.startswith("another file was opened"),
                 None if ended is None else ended.message)
    checks.check("the demo .blend opens with both armatures",
                 {"Captured", "Synthesized"} <= set(bpy.data.objects.keys()),
                 sorted(bpy.data.objects.keys()))
    yield from show_sidebar()
    new = settings()
    new.model.filepath = str(out / "default.npz")
    mocap("load_model")
    new.rig.armature = bpy.data.objects["Synthesized"]
    mocap("bone_map_auto")
    new.source.kind = 'FILE'
    new.source.sensor_file = str(args.repo / "out" / "demo_sensors.csv")
    start_live(checks, runtime, "usable after the file load")
    yield 1.0
    checks.check("after the file load: frames shown", frames_shown(runtime) > 0,
                 frames_shown(runtime))
    checks.check("Stop Live", mocap("live_stop") == {'FINISHED'} and not live_running(runtime))
    yield 0.5

    # Wii Remotes: none here; the setup steps are a short status and a copy button
    new.source.kind = 'WII'
    result = mocap("devices_scan")
    yield from wait_for(lambda: not runtime.state.scanning, 10)
    message = runtime.state.scan_message
    checks.check("Scan without remotes explains why", result in ({'FINISHED'}, {'RUNNING_MODAL'})
                 and bool(message), message.splitlines()[0] if message else "")
    mocap("copy_text", text=message)
    checks.check("Copy Setup Steps fills the clipboard",
                 bpy.context.window_manager.clipboard == message,
                 f"{len(bpy.context.window_manager.clipboard)} characters")
    yield from sidebar_pages(checks, "source-wii")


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

"""Draw the recommended strapping as pictures: ``addon/images/strapping.png`` and one a sensor,
``strapping-<n>.png``.

    python scripts/draw_strapping.py [--output-dir DIR]

A front view of the embedded CMU skeleton (subject 01) at rest, with each sensor of the default
layout (``SensorLayout.default()``) drawn where it is strapped: a Wii Remote (white) or a Nunchuk
(grey) along its limb, its front end dark (the IR end of a remote, the C/Z end of a Nunchuk), an
arrow for the face that looks out (the buttons, the stick) and the sensor's number, which is its
row in the add-on's Strapping Guide. Each sensor's own picture (small: beside its row of text)
shows the body with that sensor alone, ringed. Everything comes from the core's layout and
skeleton, so the pictures change with them; run this again when they do (the same matplotlib
draws the same bytes: no date or version is written into the files).
"""

import argparse
import sys
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
OUTPUT_DIR = REPO_ROOT / "addon" / "images"
#: The take whose skeleton is drawn (its rest pose: the T-pose the layout's offsets are of).
SKELETON_TAKE = "01_01"
#: Picture sizes, px (square: Blender shows previews square): the whole strapping, one sensor.
SIZE_PX = 512
SENSOR_SIZE_PX = 160
#: Device sizes along and across the limb, m (a Wii Remote is 14.8 x 3.6 cm, a Nunchuk about
#: 10 x 3.8), and how far a device sits off the bone's line toward its face, m.
DEVICE_SIZE_M = {"wiimote": (0.148, 0.036), "nunchuk": (0.10, 0.038)}
FRONT_CAP_M = 0.025
DEVICE_GAP_M = 0.035
ARROW_M = 0.07
COLOURS = {"bone": "#9aa0a6", "wiimote": "#f4f4f4", "nunchuk": "#b8b8b8", "front": "#2f6fd6",
           "outline": "#202020", "arrow": "#f0b429", "text": "#e8e8e8"}


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output-dir", type=Path, default=OUTPUT_DIR,
                        help="where the PNGs go")
    return parser.parse_args(argv)


def rest_positions(skeleton):
    """World positions ``(J, 3)`` m of the skeleton's joints at rest (Y up)."""
    return skeleton.rest_points()[:skeleton.n_joints]


def sensor_places(skeleton, layout):
    """Per sensor ``(name, device, centre (3,), along (3,), face (3,))``: where its device
    sits at rest (its bone's position plus its offset), the unit direction its front end
    points along and the unit direction its face looks (world, Y up: at rest every bone's
    frame is the world's)."""
    positions = rest_positions(skeleton)
    places = []
    for spec, joint in zip(layout.sensors, layout.resolve(skeleton)):
        along, face = spec.axes()
        places.append((spec.name, spec.device, positions[joint] + np.asarray(spec.offset),
                       along, face))
    return places


def draw_device(axes, device, centre, along, face, number):
    """One device as a rounded rectangle along ``along`` (front view: x, y), its front end
    dark, moved off the bone toward ``face``, with the face's arrow and ``number``."""
    from matplotlib.patches import FancyArrow, Polygon

    direction = along[:2] / max(np.linalg.norm(along[:2]), 1e-9)
    across = np.array([-direction[1], direction[0]])
    out = face[:2] if np.linalg.norm(face[:2]) > 0.3 else across
    out = out / np.linalg.norm(out)
    if np.dot(out, across) < 0:
        across = -across
    middle = centre[:2] + DEVICE_GAP_M * out
    length, width = DEVICE_SIZE_M[device]

    def box(start, stop):
        a, b = middle + start * direction, middle + stop * direction
        half = 0.5 * width * across
        return Polygon([a - half, b - half, b + half, a + half], closed=True)

    body = box(-0.5 * length, 0.5 * length)
    body.set(facecolor=COLOURS[device], edgecolor=COLOURS["outline"], linewidth=1.2, zorder=3)
    axes.add_patch(body)
    cap = box(0.5 * length - FRONT_CAP_M, 0.5 * length)
    cap.set(facecolor=COLOURS["front"], edgecolor=COLOURS["outline"], linewidth=1.2, zorder=4)
    axes.add_patch(cap)
    if np.linalg.norm(face[:2]) > 0.3:  # a face seen edge-on from the front gets its arrow
        start = middle + 0.5 * width * out
        axes.add_patch(FancyArrow(*start, *(ARROW_M * out), width=0.008, head_width=0.03,
                                  head_length=0.025, color=COLOURS["arrow"], zorder=5,
                                  length_includes_head=True))
    label = middle + (0.5 * width + ARROW_M + 0.045) * out
    axes.text(*label, str(number), ha="center", va="center", fontsize=15, weight="bold",
              color=COLOURS["text"], zorder=6)


def draw(output, highlight=None):
    """Write a picture to ``output``: every sensor numbered with the legend, or with
    ``highlight`` (a sensor's index) that sensor alone, ringed, and no legend."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot
    from matplotlib.patches import Circle, Patch

    from mocap_core import SensorLayout, default_takes, read_take

    path = next(p for p in default_takes() if p.name.startswith(SKELETON_TAKE + "."))
    motion, _ = read_take(path)
    skeleton = motion.skeleton
    positions = rest_positions(skeleton)
    size = SIZE_PX if highlight is None else SENSOR_SIZE_PX
    figure = pyplot.figure(figsize=(size / 100, size / 100), dpi=100)
    axes = figure.add_axes((0, 0.1, 1, 0.9) if highlight is None else (0, 0, 1, 1))
    axes.set_aspect("equal")
    axes.axis("off")
    for joint, parent in enumerate(skeleton.parents):
        if parent >= 0:
            segment = positions[[parent, joint]]
            axes.plot(segment[:, 0], segment[:, 1], color=COLOURS["bone"], linewidth=4,
                      solid_capstyle="round", zorder=1)
    head = positions[skeleton.index("Head")]
    axes.add_patch(Circle(head[:2] + [0, 0.09], 0.09, facecolor="none",
                          edgecolor=COLOURS["bone"], linewidth=4, zorder=1))
    places = sensor_places(skeleton, SensorLayout.default(skeleton))
    for number, (_, device, centre, along, face) in enumerate(places, start=1):
        if highlight is None:
            draw_device(axes, device, centre, along, face, number)
        elif number == highlight + 1:
            draw_device(axes, device, centre, along, face, "")
            axes.add_patch(Circle(centre[:2], 0.16, facecolor="none", edgecolor=COLOURS["arrow"],
                                  linewidth=3, zorder=7))
    if highlight is not None:
        axes.set_xlim(-0.85, 0.85)
        axes.set_ylim(-1.0, 0.7)
        save(figure, output)
        return
    for x, side in ((-0.62, "right"), (0.62, "left")):
        axes.text(x, -0.95, f"their {side}", ha="center", color=COLOURS["text"], fontsize=11)
    axes.set_xlim(-0.85, 0.85)
    axes.set_ylim(-1.05, 0.65)
    legend = [Patch(facecolor=COLOURS["wiimote"], edgecolor=COLOURS["outline"],
                    label="Wii Remote"),
              Patch(facecolor=COLOURS["nunchuk"], edgecolor=COLOURS["outline"], label="Nunchuk"),
              Patch(facecolor=COLOURS["front"], edgecolor=COLOURS["outline"],
                    label="IR / C-Z end"),
              Patch(facecolor=COLOURS["arrow"], label="face out")]
    figure.legend(handles=legend, loc="lower center", ncol=2, frameon=False, fontsize=11,
                  labelcolor=COLOURS["text"])
    save(figure, output)


def save(figure, output):
    """Write ``figure`` as a transparent PNG without metadata that changes (no date, no
    version) and close it."""
    from matplotlib import pyplot

    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, transparent=True, metadata={"Software": None})
    pyplot.close(figure)


def main(argv=None):
    from mocap_core import SensorLayout

    args = parse_args(sys.argv[1:] if argv is None else argv)
    outputs = [args.output_dir / "strapping.png"]
    draw(outputs[0])
    for index in range(len(SensorLayout.default().sensors)):
        outputs.append(args.output_dir / f"strapping-{index + 1}.png")
        draw(outputs[-1], highlight=index)
    for path in outputs:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

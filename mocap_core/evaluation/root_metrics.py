"""Root and feet metrics: does the synthesized body travel, turn, stand and jump as captured?

Issue 20's definitions, for one take: the capture (a :class:`~mocap_core.motion.Motion` at the
model's rate) against the synthesized motion on a driven skeleton (its root positions, root
rotations and the world positions of its foot and toe joints, with the driven skeleton's floor
heights of those joints). Each function returns the per-window, per-frame or per-joint-frame
values, so a report pools them over takes by concatenation:

- :func:`travel_errors`: per window of :data:`WINDOW_S` s, ``|synthesized distance - captured
  distance| / captured distance`` (%), the distance being the root's horizontal displacement
  over the window, for the windows where the capture moves more than :data:`MIN_TRAVEL_M`;
- :func:`height_errors`: per frame ``|(y_s - median y_s) - (y_c - median y_c)|`` (cm) of the
  root's height, each about its own take's median (skeletons of other heights compare fairly);
- :func:`heading_errors`: per window the difference of the root's yaw change (deg);
- :func:`foot_errors`: on the capture's planted frames of each foot and toe joint
  (:func:`~mocap_core.foot_contacts.planted`), the synthesized joint's horizontal speed (cm/s,
  *skate*) and its distance from the driven skeleton's floor of that joint (cm, *float*); the
  same of the capture against itself (its own floors) is the reference.

Windows: :data:`WINDOW_S` s long, starting every :data:`WINDOW_HOP_S` s, the last one ending
at the take's last frame; a take shorter than a window is one window.
"""

import numpy as np

from ..foot_contacts import horizontal_speeds, joint_floors, planted
from ..leg_ik import Legs
from ..root_features import headings

WINDOW_S = 2.0
WINDOW_HOP_S = 1.0
#: Windows where the capture's root moves less than this (m) are not scored for travel.
MIN_TRAVEL_M = 0.3


def windows(n, fps, length_s=WINDOW_S, hop_s=WINDOW_HOP_S):
    """``[(first, last)]`` frame pairs of the windows of a take of ``n`` frames (see the module
    docstring)."""
    length = int(round(length_s * fps))
    hop = max(1, int(round(hop_s * fps)))
    if n <= length + 1:
        return [(0, n - 1)]
    starts = list(range(0, n - 1 - length + 1, hop))
    if starts[-1] + length < n - 1:
        starts.append(n - 1 - length)
    return [(s, s + length) for s in starts]


def travel_errors(root_synth, root_true, fps):
    """``(w,)`` % travel error per scored window (see the module docstring); ``root_* (n, 3)``
    m."""
    errors = []
    for first, last in windows(len(root_true), fps):
        truth = np.linalg.norm(root_true[last, [0, 2]] - root_true[first, [0, 2]])
        if truth > MIN_TRAVEL_M:
            synth = np.linalg.norm(root_synth[last, [0, 2]] - root_synth[first, [0, 2]])
            errors.append(100.0 * abs(synth - truth) / truth)
    return np.array(errors)


def height_errors(root_synth, root_true):
    """``(n,)`` cm: the root's height about its take's median, synthesized against captured."""
    synth = root_synth[:, 1] - np.median(root_synth[:, 1])
    truth = root_true[:, 1] - np.median(root_true[:, 1])
    return 100.0 * np.abs(synth - truth)


def heading_errors(rotations_synth, rotations_true, fps):
    """``(w,)`` deg: per window, the difference between the synthesized and the captured change
    of the root's heading (root rotations ``(n, 4)`` wxyz)."""
    synth = np.unwrap(headings(rotations_synth))
    truth = np.unwrap(headings(rotations_true))
    return np.array([np.degrees(abs((synth[b] - synth[a]) - (truth[b] - truth[a])))
                     for a, b in windows(len(truth), fps)])


def contact_points(skeleton):
    """Skeleton joints of the feet's contact points: left foot, left toe, right foot, right toe
    (a missing toe: its foot); None when the skeleton has no legs."""
    try:
        legs = Legs(skeleton, [])
    except ValueError:
        return None
    return [j for leg in legs.legs for j in (leg.foot, leg.toe if leg.toe >= 0 else leg.foot)]


def foot_errors(points_synth, floors_synth, points_true, fps):
    """Skate (cm/s) and float (cm) on the capture's planted joint-frames -> dict of flat arrays
    ``skate``, ``float`` and the capture's own ``skate_capture``, ``float_capture``.

    ``points_* (n, P, 3)`` m: world positions of the contact points (synthesized on the driven
    skeleton, captured); ``floors_synth (P,)`` m: the driven skeleton's floor of each point."""
    floors_true = joint_floors(points_true[..., 1])
    mask = planted(points_true, fps, floors_true)
    return {
        "skate": 100.0 * horizontal_speeds(points_synth, fps)[mask],
        "float": None if floors_synth is None else
        100.0 * np.abs(points_synth[..., 1] - floors_synth)[mask],
        "skate_capture": 100.0 * horizontal_speeds(points_true, fps)[mask],
        "float_capture": 100.0 * np.abs(points_true[..., 1] - floors_true)[mask],
    }


#: The root and feet metrics of a report (per take, action and overall), its JSON keys: the
#: issue's five, the capture's own skate and float beside them, and the body angle error (deg)
#: of the output poses once the feet are planted (the legs' IK).
ROOT_METRICS = ("root_travel_error_pct", "root_height_error_cm", "heading_error_deg",
                "foot_skate_cm_s", "foot_float_cm", "foot_skate_capture_cm_s",
                "foot_float_capture_cm", "joint_angle_deg_body_planted")


def driven_skeleton(take, package):
    """The skeleton a take's synthesized motion drives in the evaluation: the take's own (its
    subject's leg lengths) when it is a BVH take with two legs and the model's joints, else the
    model's."""
    motion = take.motion
    if motion is None or contact_points(motion.skeleton) is None or any(
            name not in motion.skeleton.names for name in package.joint_names):
        return package.skeleton
    return motion.skeleton


def root_errors(take, package, track, skeleton, floors, q_true):
    """The per-window/frame values of :data:`ROOT_METRICS` for one take -> dict of arrays (None
    where undefined: a database take has no captured root; ``floors`` None: no floor known).

    ``track``: the :class:`~mocap_core.root_motion.RootTrack` on ``skeleton``; ``floors (4,)``
    m: the driven skeleton's floors of the contact points; ``q_true (n, 4K)``: the captured
    poses (for the body angle of the planted output poses)."""
    from .. import quat
    from ..motion import Motion
    from .metrics import body_angle_error, joint_angle_error, root_column

    fps = package.fps
    planted_body = body_angle_error(joint_angle_error(track.poses, q_true),
                                    root_column(package.skeleton, package.joint_names))
    out = dict.fromkeys(ROOT_METRICS)
    out["joint_angle_deg_body_planted"] = planted_body
    if take.motion is None:
        return out
    truth = take.motion.resample(fps)
    points = contact_points(skeleton)
    base = Motion(skeleton, np.zeros((1, 3)), quat.identity((1, skeleton.n_joints)), fps)
    synth = base.with_pose_vectors(package.joint_names, track.poses, track.root_positions)
    synth_positions, _ = synth.forward_kinematics()
    true_positions, _ = truth.forward_kinematics()
    out.update({
        "root_travel_error_pct": travel_errors(track.root_positions, truth.root_positions, fps),
        "root_height_error_cm": height_errors(track.root_positions, truth.root_positions),
        "heading_error_deg": heading_errors(synth.rotations[:, 0], truth.rotations[:, 0], fps),
    })
    truth_points = contact_points(truth.skeleton)
    if points is not None and truth_points is not None:
        feet = foot_errors(synth_positions[:, points],
                           None if floors is None else np.asarray(floors).reshape(-1),
                           true_positions[:, truth_points], fps)
        out.update({"foot_skate_cm_s": feet["skate"], "foot_float_cm": feet["float"],
                    "foot_skate_capture_cm_s": feet["skate_capture"],
                    "foot_float_capture_cm": feet["float_capture"]})
    return out

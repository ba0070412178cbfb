"""Evaluation reports: text tables, Markdown tables and per-frame error plots.

Formats the reports of :func:`~.runner.evaluate_takes` / :func:`~.runner.evaluate_packages`;
plots need matplotlib (imported on use).
"""

from pathlib import Path

import numpy as np

from ..errors import MocapError
from ..fileio import replacing

#: Widest line of a text table: a wider one is cut into parts that each repeat the first column.
TABLE_WIDTH = 100

#: ``(report key, text title, Markdown title, format)`` of the project's metrics.
POSE_COLUMNS = (
    ("normalized_rms", "NRMS", "normalized RMS", "{:.4f}"),
    ("joint_angle_deg", "angle deg", "joint angle (deg)", "{:.2f}"),
    ("joint_angle_deg_body", "body deg", "body angle (deg)", "{:.2f}"),
    ("root_tilt_deg", "root tilt deg", "root tilt (deg)", "{:.2f}"),
    ("jitter", "jitter mm/f^3", "jitter (mm/frame³)", "{:.2f}"),
    ("jitter_ground_truth", "truth mm/f^3", "truth jitter (mm/frame³)", "{:.2f}"),
)
#: The field's metrics (TransPose / PIP, on the reduced pose; :mod:`.metrics`).
FIELD_COLUMNS = (
    ("sip_deg", "SIP deg", "SIP error (deg)", "{:.2f}"),
    ("global_angle_deg", "global deg", "global angle (deg)", "{:.2f}"),
    ("position_error_cm", "position cm", "position error (cm)", "{:.2f}"),
    ("jitter_m_s3", "jitter m/s^3", "jitter (m/s³)", "{:.1f}"),
    ("jitter_ground_truth_m_s3", "truth m/s^3", "truth jitter (m/s³)", "{:.1f}"),
)
#: The root and the feet (:mod:`.root_metrics`): the synthesized motion, the capture's own
#: skate and float beside it, and the body angle of the output poses with the feet planted.
ROOT_TABLE_COLUMNS = (
    ("root_travel_error_pct", "travel %", "root travel error (%)", "{:.1f}"),
    ("root_height_error_cm", "height cm", "root height error (cm)", "{:.1f}"),
    ("heading_error_deg", "heading deg", "heading error (deg)", "{:.1f}"),
    ("foot_skate_cm_s", "skate cm/s", "foot skate (cm/s)", "{:.1f}"),
    ("foot_skate_capture_cm_s", "capt. cm/s", "capture's skate (cm/s)", "{:.1f}"),
    ("foot_float_cm", "float cm", "foot float (cm)", "{:.1f}"),
    ("foot_float_capture_cm", "capt. cm", "capture's float (cm)", "{:.1f}"),
    ("joint_angle_deg_body_planted", "planted deg", "body angle, feet planted (deg)",
     "{:.2f}"),
)
#: Columns shown without the spread: the ground truth's jitter and the capture's own skate and
#: float are the same for every seed.
TRUTH_KEYS = ("jitter_ground_truth", "jitter_ground_truth_m_s3", "foot_skate_capture_cm_s",
              "foot_float_capture_cm")
#: What the text tables say about their units (four lines).
UNITS_NOTE = ("Angles in deg; jitter mm/f^3 in mm/frame^3. The second table of each set: the "
              "field's metrics\nas TransPose and PIP define them (SIP error, global angle, "
              "position error, jitter).\nThe third: the root and the feet (travel per 2 s "
              "window, height about the median, planted feet's\nskate and float, and the capture's "
              "own; the body angle with the feet planted).")
#: Said after the seeds when the tables show a spread.
_SPREAD_NOTE = " (± is the std across seeds)"


def _cell(entry, key, fmt, with_spread, separator=" ± "):
    """``entry[key]`` formatted, with the spread when ``with_spread`` (never for the truth's
    jitter); ``-`` when undefined."""
    value = entry.get(key)
    if value is None:
        return "-"
    spread = entry.get("spread", {}).get(key)
    if with_spread and spread is not None and key not in TRUTH_KEYS:
        return fmt.format(value) + separator + fmt.format(spread)
    return fmt.format(value)


def _text_table(header, rows, width=TABLE_WIDTH):
    """Aligned columns (the first left, the others right), a rule under the header; a table
    wider than ``width`` characters becomes several, each with the first column again."""
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    parts, columns = [], []
    for i in range(1, len(header)):
        if columns and widths[0] + sum(widths[c] + 2 for c in columns + [i]) > width:
            parts.append(columns)
            columns = []
        columns.append(i)
    parts.append(columns)
    tables = []
    for columns in parts:
        chosen = [0] + columns
        lines = ["  ".join(str(r[i]).ljust(widths[i]) if i == 0 else str(r[i]).rjust(widths[i])
                           for i in chosen)
                 for r in [header] + rows]
        lines.insert(1, "  ".join("-" * widths[i] for i in chosen))
        tables.append("\n".join(lines))
    return "\n\n".join(tables)


def _metric_table(first, labelled_entries, columns, with_spread, frames=False):
    """A text table of ``(label, entry)`` rows with ``columns`` (and the frame count)."""
    header = [first] + [title for _, title, _, _ in columns] + (["frames"] if frames else [])
    rows = [[label] + [_cell(entry, key, fmt, with_spread, "±") for key, _, _, fmt in columns]
            + ([str(entry["frames"])] if frames else [])
            for label, entry in labelled_entries]
    return _text_table(header, rows)


def _table_set(first, labelled_entries, with_spread, frames=False):
    """The project's metrics, the field's, then the root and feet, as three text tables."""
    return "\n\n".join([_metric_table(first, labelled_entries, POSE_COLUMNS, with_spread, frames),
                         _metric_table(first, labelled_entries, FIELD_COLUMNS, with_spread),
                         _metric_table(first, labelled_entries, ROOT_TABLE_COLUMNS, with_spread)])


def format_report(report, label=None):
    """A readable text report of one :func:`evaluate_takes` result: overall (mean ± std over
    seeds), per take and per action (means; the spreads are in the JSON report), per joint.
    Each of the first three as three tables, the project's metrics, the field's and the root's
    and feet's."""
    spread = len(report["seeds"]) > 1
    takes = [(f"{name} ({entry['action'] or '?'})", entry)
             for name, entry in report["per_take"].items()]
    joints = [[name, _cell(entry, "joint_angle_deg", "{:.2f}", spread, "±")]
              for name, entry in report["per_joint"].items()]
    return "\n".join([
        f"method {label or report['method']} ({report['solve']} solve): {report['frames']} "
        f"frames per seed, seeds "
        f"{', '.join(str(s) for s in report['seeds'])}{_SPREAD_NOTE if spread else ''}",
        UNITS_NOTE, "",
        _table_set("overall", [("all takes", report)], spread), "",
        _table_set("take", takes, False, frames=True), "",
        _table_set("action", list(report["per_action"].items()), False, frames=True), "",
        _text_table(["joint", "angle deg"], joints)])


def format_comparison(reports, labels):
    """Methods side by side: the overall metrics (mean ± std over seeds) of each report, the
    project's, the field's and the root's and feet's, then the body joint-angle error (deg) per
    action, one row per action of the takes."""
    spread = len(reports[0]["seeds"]) > 1
    overall = _table_set("method", list(zip(labels, reports)), spread)
    actions = list(reports[0]["per_action"])
    per_action = _text_table(
        ["body deg by action"] + list(labels),
        [[action] + [_cell(r["per_action"][action], "joint_angle_deg_body", "{:.2f}", False)
                     for r in reports] for action in actions])
    solves = "; ".join(f"{label}: {report['solve']}" for label, report in zip(labels, reports))
    return "\n".join([f"seeds {', '.join(str(s) for s in reports[0]['seeds'])}; "
                      f"{reports[0]['frames']} frames per seed{_SPREAD_NOTE if spread else ''}",
                      f"solve (offline: each take as a whole, looking ahead; causal: as Live): "
                      f"{solves}", UNITS_NOTE, "", overall,
                      "", per_action])


def markdown_table(reports, labels, columns=POSE_COLUMNS):
    """A Markdown table, one row per method: ``columns`` (:data:`POSE_COLUMNS`, the project's
    metrics, :data:`FIELD_COLUMNS`, the field's, or :data:`ROOT_TABLE_COLUMNS`, the root's and
    feet's), each mean ± std over the seeds."""
    header = ["method"] + [title for _, _, title, _ in columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, report in zip(labels, reports):
        spread = len(report["seeds"]) > 1
        row = [label] + [_cell(report, key, fmt, spread) for key, _, _, fmt in columns]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def markdown_action_table(reports, labels, key="joint_angle_deg_body", fmt="{:.2f}"):
    """A Markdown table of one metric (default: body angle, deg) by action: one row per method,
    one column per action of the takes (every action present)."""
    actions = list(reports[0]["per_action"])
    lines = ["| method | " + " | ".join(actions) + " |", "|---|" + "---|" * len(actions)]
    for label, report in zip(labels, reports):
        cells = [_cell(report["per_action"][action], key, fmt, False) for action in actions]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_frame_errors(evaluation, path, take=None):
    """Write the per-frame error of every model over one take to ``path`` (PNG; the paper's
    Figure 3 style): normalized RMS and body joint-angle error (deg) against time (s), one line
    per model, first seed. ``take``: take name (default: the first). Needs matplotlib (Agg
    backend); :class:`MocapError` if it is missing or the take is unknown."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise MocapError("--plot needs matplotlib (pip install matplotlib)") from None
    take = next(iter(evaluation.frame_errors)) if take is None else take
    if take not in evaluation.frame_errors:
        raise MocapError(f"no take named {take!r} to plot")
    figure, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for label, series in zip(evaluation.labels, evaluation.frame_errors[take]):
        times = np.arange(len(series["normalized_rms"])) / evaluation.fps
        axes[0].plot(times, series["normalized_rms"], label=label, linewidth=1)
        axes[1].plot(times, series["joint_angle_deg_body"], label=label, linewidth=1)
    axes[0].set_ylabel("normalized RMS")
    axes[1].set_ylabel("body joint angle (deg)")
    axes[1].set_xlabel("time (s)")
    axes[0].set_title(f"per-frame error on take {take}")
    axes[0].legend(loc="upper right")
    figure.tight_layout()
    try:
        with replacing(path) as partial:
            figure.savefig(partial, dpi=100, format=Path(path).suffix[1:].lower() or "png")
    except ValueError as error:  # a format matplotlib does not write
        raise MocapError(f"{path}: cannot write the plot: {error}") from None
    finally:
        plt.close(figure)

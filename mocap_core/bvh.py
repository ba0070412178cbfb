"""BVH files in and out: any hierarchy, channel layout and rotation order; plain, .gz or .xz.

Reading (:func:`read_bvh`):

- Each joint keeps its channel layout (any subset and order of ``X/Y/Zposition`` and
  ``X/Y/Zrotation``; the names are matched case-insensitively). Rotation channels are intrinsic
  Euler angles in channel order: ``Zrotation Yrotation Xrotation`` means ``Rz * Ry * Rx``
  (scipy ``from_euler("ZYX", ..., degrees=True)``).
- Position channels replace the joint's OFFSET components they name (the root's channels are its
  world position; a non-root joint's become :attr:`Motion.translations`).
- Line endings LF, CRLF, CR or mixed; tabs or spaces; ``End Site`` blocks; a path ending in
  ``.gz`` or ``.xz`` is decompressed transparently.
- Every defect raises :class:`BVHError` with one line ``<file>:<line>: <what is wrong>``.

Writing (:func:`write_bvh`) reproduces each joint's channel layout (CMU-style ZYX when the
motion has none) and writes lengths back in the motion's source unit.

Length unit (``unit`` = metres per BVH length unit). ``unit=None`` guesses it:

from the rest-pose size ``h``, the largest extent over X, Y, Z of the joints and end sites, in
file units: ``h < 7`` metres; ``7 <= h < 45`` the CMU unit 0.056444 m (1/0.45 inch: every CMU
take, about 30 units tall); ``45 <= h < 100`` inches (0.0254); ``100 <= h < 500`` centimetres
(0.01); ``h >= 500`` millimetres (0.001). The size decides even for the CMU hierarchy, so a CMU
skeleton written in metres reads back in metres.
"""

import gzip
import lzma
import os
import warnings
import zlib

import numpy as np

from . import limits, quat
from .data import take_stem
from .errors import BVHError
from .fileio import not_a_regular_file
from .motion import Motion
from .skeleton import Skeleton

#: Metres per CMU length unit (1/0.45 inch).
CMU_UNIT = 0.056444

#: ``(upper bound of the rest-pose size in file units, metres per unit)``, see the module doc.
UNIT_BY_SIZE = ((7.0, 1.0), (45.0, CMU_UNIT), (100.0, 0.0254), (500.0, 0.01), (np.inf, 0.001))

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CANONICAL_CHANNEL = {name.lower(): name for name in CHANNEL_NAMES}
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _opener(path):
    """``open``, ``gzip.open`` or ``lzma.open``, chosen by the name of ``path``."""
    name = os.fspath(path).lower()
    if name.endswith(".gz"):
        return gzip.open
    if name.endswith(".xz"):
        return lzma.open
    return open


def _read_text(path):
    """The text of ``path`` (decompressed if .gz/.xz): UTF-8, or Latin-1 if it is not UTF-8.

    At most ``limits.MAX_TEXT_BYTES`` are read (also of a decompressed file).
    """
    source = os.fspath(path)
    problem = not_a_regular_file(source)
    if problem:
        raise BVHError(f"{source}: cannot read: {problem}")
    try:
        with _opener(path)(path, "rb") as stream:
            data = stream.read(limits.MAX_TEXT_BYTES + 1)
    except (EOFError, lzma.LZMAError, gzip.BadGzipFile, zlib.error) as exc:
        raise BVHError(f"{source}:1: cannot decode the file ({exc})") from None
    if len(data) > limits.MAX_TEXT_BYTES:
        raise BVHError(f"{source}: more than {limits.MAX_TEXT_BYTES // 2 ** 20} MiB of text, "
                       "larger than this program reads")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


class _Joint:
    """One parsed joint: name, parent, offset (file units), channels, end site."""

    def __init__(self, name, parent):
        self.name = name
        self.parent = parent
        self.offset = None
        self.channels = ()
        self.end_site = None


class _HierarchyParser:
    """Parser of the HIERARCHY section, token by token with line numbers (a stack of the open
    joints, no recursion)."""

    def __init__(self, source, lines):
        self.source = source
        self.tokens = [(token, number) for number, line in enumerate(lines, 1)
                       for token in line.split()]
        self.pos = 0
        self.joints = []
        self.names = set()
        self.last_line = len(lines)

    def error(self, line, message):
        return BVHError(f"{self.source}:{line}: {message}")

    def peek(self):
        if self.pos < len(self.tokens):
            return self.tokens[self.pos]
        return None, self.last_line

    def next(self, what):
        token, line = self.peek()
        if token is None:
            raise self.error(line, f"unexpected end of hierarchy, expected {what}")
        self.pos += 1
        return token, line

    def expect(self, keyword):
        token, line = self.next(repr(keyword))
        if token.upper() != keyword.upper():
            raise self.error(line, f"expected {keyword!r}, found {token!r}")
        return line

    def rest_of_line(self, line, what):
        """Tokens on ``line`` from here on (a joint name may contain spaces), minus a ``{``."""
        words = []
        while self.peek()[0] is not None and self.peek()[1] == line and self.peek()[0] != "{":
            words.append(self.next(what)[0])
        if not words:
            raise self.error(line, f"missing {what}")
        return " ".join(words)

    def numbers(self, count, what):
        values = []
        for _ in range(count):
            token, line = self.next(f"{count} numbers for {what}")
            try:
                value = float(token)
            except ValueError:
                raise self.error(line, f"{what}: {token!r} is not a number") from None
            if not abs(value) <= limits.MAX_BVH_LENGTH:
                raise self.error(line, f"{what}: {token!r} is not finite or beyond "
                                       f"+-{limits.MAX_BVH_LENGTH:g} length units")
            values.append(value)
        return values

    def parse(self):
        """The joints of the hierarchy, parents before children; iterative, so a chain of any
        depth (up to ``limits.MAX_JOINTS`` joints) parses."""
        self.expect("HIERARCHY")
        token, line = self.next("ROOT")
        if token.upper() != "ROOT":
            raise self.error(line, f"expected 'ROOT', found {token!r}")
        open_joints = [self.open_joint(self.rest_of_line(line, "root name"), -1, line)]
        while open_joints:
            if self.joint_item(open_joints[-1], open_joints):
                open_joints.pop()
        token, line = self.peek()
        if token is not None:
            raise self.error(line, f"unexpected {token!r} after the root joint's closing '}}' "
                                   "(only one ROOT is supported)")
        return self.joints

    def open_joint(self, name, parent, line):
        """Add the joint ``name`` and read its ``{`` -> its index."""
        problem = joint_name_problem(name)
        if problem:
            raise self.error(line, f"joint name {name!r}: {problem}")
        if name in self.names:
            raise self.error(line, f"duplicate joint name {name!r}")
        if len(self.joints) >= limits.MAX_JOINTS:
            raise self.error(line, f"more than {limits.MAX_JOINTS} joints")
        self.names.add(name)
        self.joints.append(_Joint(name, parent))
        self.expect("{")
        return len(self.joints) - 1

    def joint_item(self, index, open_joints):
        """Read the next item of the open joint ``index`` (a child joint is pushed onto
        ``open_joints``) -> True when it was the joint's closing ``}``."""
        joint = self.joints[index]
        name = joint.name
        token, line = self.next("'}'")
        keyword = token.upper()
        if keyword == "}":
            if joint.offset is None:
                raise self.error(line, f"joint {name!r} has no OFFSET")
            return True
        if keyword == "OFFSET":
            joint.offset = self.numbers(3, f"OFFSET of {name}")
        elif keyword == "CHANNELS":
            joint.channels = self.channels(name, line)
        elif keyword == "JOINT":
            open_joints.append(self.open_joint(self.rest_of_line(line, "joint name"), index, line))
        elif keyword == "END":  # only a joint's first End Site is kept
            if self.peek()[0] is not None and self.peek()[0].upper() == "SITE":
                self.next("Site")
            joint.end_site = self.end_site(name) if joint.end_site is None else joint.end_site
        elif keyword in ("ROOT", "MOTION"):
            raise self.error(line, f"missing '}}' before {token!r} (joint {name!r} is open)")
        else:
            raise self.error(line, f"unexpected {token!r} in joint {name!r}")
        return False

    def channels(self, name, line):
        count_token, line = self.next("channel count")
        try:
            count = int(count_token)
        except ValueError:
            raise self.error(line, f"channel count {count_token!r} is not an integer") from None
        if not 0 <= count <= 6:
            raise self.error(line, f"channel count {count} of {name!r} is not between 0 and 6")
        channels = []
        for _ in range(count):
            token, token_line = self.next(f"{count} channel names")
            if token_line != line:
                raise self.error(line, f"CHANNELS {count} of {name!r} lists only "
                                       f"{len(channels)} channel names")
            canonical = _CANONICAL_CHANNEL.get(token.lower())
            if canonical is None:
                raise self.error(token_line, f"unknown channel {token!r} in joint {name!r}")
            if canonical in channels:
                raise self.error(token_line, f"channel {canonical} repeated in joint {name!r}")
            channels.append(canonical)
        return tuple(channels)

    def end_site(self, name):
        self.expect("{")
        token, line = self.next("OFFSET")
        if token.upper() != "OFFSET":
            raise self.error(line, f"expected 'OFFSET' in the End Site of {name!r}, "
                                   f"found {token!r}")
        offset = self.numbers(3, f"End Site OFFSET of {name}")
        self.expect("}")
        return offset


def _split_lines(text):
    """Lines of ``text`` whatever its line endings (LF, CRLF, CR, mixed)."""
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def _find_motion_line(source, lines):
    for number, line in enumerate(lines):
        if line.strip().upper() == "MOTION":
            return number
    raise BVHError(f"{source}:{len(lines)}: no MOTION section")


def _header_value(source, lines, start, label, convert):
    """Parse ``Frames: N`` / ``Frame Time: t`` on the first non-blank line from ``lines[start]``.

    Returns ``(value, index of that line)`` (0-based).
    """
    number = next((i for i in range(start, len(lines)) if lines[i].strip()), None)
    if number is None:
        raise BVHError(f"{source}:{len(lines)}: missing '{label}:' line")
    line = lines[number]
    head, sep, value = line.partition(":")
    if not sep or " ".join(head.split()).lower() != label.lower():
        raise BVHError(f"{source}:{number + 1}: expected '{label}: ...', found {line.strip()!r}")
    try:
        return convert(value.strip()), number
    except ValueError:
        raise BVHError(f"{source}:{number + 1}: {label} {value.strip()!r} is not valid") from None


def _read_frames(source, lines, first, n_frames, n_channels, length_columns):
    """``(n_frames, n_channels) float64`` from the data rows starting at ``lines[first]``;
    every value finite, those of the position channels ``length_columns`` within
    ``limits.MAX_BVH_LENGTH``."""
    rows = [(number, line) for number, line in enumerate(lines[first:], first + 1)
            if line.strip()]
    for number, line in rows[:n_frames]:
        found = len(line.split())
        if found != n_channels:
            raise BVHError(f"{source}:{number}: expected {n_channels} numbers, found {found}")
    if len(rows) < n_frames:
        last = rows[-1][0] if rows else first
        raise BVHError(f"{source}:{last}: Frames: says {n_frames}, "
                       f"but only {len(rows)} rows of data are present")
    if len(rows) > n_frames:
        raise BVHError(f"{source}:{rows[n_frames][0]}: unexpected data after the {n_frames} "
                       "frames declared by Frames:")
    text = " ".join(line for _, line in rows)
    try:
        values = np.array(text.split(), dtype=np.float64)
    except ValueError:
        _raise_bad_number(source, rows)
    values = values.reshape(n_frames, n_channels)
    bad = ~np.isfinite(values)
    with np.errstate(invalid="ignore"):
        bad[:, length_columns] |= np.abs(values[:, length_columns]) > limits.MAX_BVH_LENGTH
    if bad.any():
        row, col = np.argwhere(bad)[0]
        number, line = rows[row]
        what = "a position beyond +-{:g} length units".format(limits.MAX_BVH_LENGTH) \
            if np.isfinite(values[row, col]) else "not finite"
        raise BVHError(f"{source}:{number}: value {line.split()[col]!r} is {what}")
    return values


def _raise_bad_number(source, rows):
    """Raise the BVHError naming the first data token numpy cannot read as a number."""
    for number, line in rows:
        for token in line.split():
            try:
                np.array([token], dtype=np.float64)
            except ValueError:
                raise BVHError(f"{source}:{number}: {token!r} is not a number") from None


def _guess_unit(skeleton):
    """Metres per file unit for ``skeleton`` (offsets in file units), by the module-doc rule."""
    points = skeleton.rest_points()
    size = float(np.max(points.max(axis=0) - points.min(axis=0)))
    return next(unit for bound, unit in UNIT_BY_SIZE if size < bound)


def _euler_to_quat(values, joints, first_columns):
    """``(F, J, 4)`` local quaternions from the rotation channels; grouped by rotation order."""
    from scipy.spatial.transform import Rotation

    n_frames = values.shape[0]
    rotations = quat.identity((n_frames, len(joints)))
    groups = {}
    for j, joint in enumerate(joints):
        columns = [first_columns[j] + k for k, c in enumerate(joint.channels)
                   if c.endswith("rotation")]
        if columns:
            order = "".join(c[0] for c in joint.channels if c.endswith("rotation"))
            groups.setdefault(order, []).append((j, columns))
    for order, members in groups.items():
        indices = [j for j, _ in members]
        angles = np.stack([values[:, columns] for _, columns in members], axis=1)
        rotation = Rotation.from_euler(order, angles.reshape(-1, len(order)), degrees=True)
        rotations[:, indices] = quat.from_rotation(rotation).reshape(n_frames, len(indices), 4)
    return rotations


def _positions(values, joint, first_column, n_frames):
    """``(F, 3)`` local position of ``joint`` in file units: offset overridden by its channels."""
    positions = np.repeat(np.asarray(joint.offset, dtype=np.float64)[None], n_frames, axis=0)
    for k, channel in enumerate(joint.channels):
        if channel.endswith("position"):
            positions[:, _AXIS[channel[0]]] = values[:, first_column + k]
    return positions


def read_bvh(path, unit=None):
    """Read a BVH file (``.bvh``, ``.bvh.gz`` or ``.bvh.xz``) into a :class:`Motion`.

    ``unit``: metres per BVH length unit, None to guess it (see the module docstring). Lengths in
    the result are metres; ``Motion.unit`` keeps the unit, ``Motion.channel_layouts`` each joint's
    channels, ``Motion.name`` the file name without extensions. Raises :class:`BVHError`
    (``<file>:<line>: <message>``) on any malformed input, OSError if the file cannot be read.
    """
    source = os.fspath(path)
    lines = _split_lines(_read_text(path))
    motion_line = _find_motion_line(source, lines)
    joints = _HierarchyParser(source, lines[:motion_line]).parse()
    if not any(line.strip() for line in lines[motion_line + 1:]):
        raise BVHError(f"{source}:{motion_line + 1}: empty MOTION section")

    n_frames, frames_line = _header_value(source, lines, motion_line + 1, "Frames", int)
    if n_frames < 1:
        raise BVHError(f"{source}:{frames_line + 1}: Frames: {n_frames} (empty MOTION section)")
    problem = limits.frames_problem(n_frames)
    if problem:
        raise BVHError(f"{source}:{frames_line + 1}: Frames: {problem}")
    frame_time, time_line = _header_value(source, lines, frames_line + 1, "Frame Time", float)
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise BVHError(f"{source}:{time_line + 1}: Frame Time must be positive, "
                       f"found {frame_time}")
    problem = limits.fps_problem(1.0 / frame_time)
    if problem:
        raise BVHError(f"{source}:{time_line + 1}: Frame Time {frame_time:g} s: frame rate "
                       f"{problem}")
    widths = [len(joint.channels) for joint in joints]
    first_columns = np.concatenate([[0], np.cumsum(widths)[:-1]]).astype(int)
    length_columns = [first_columns[j] + k for j, joint in enumerate(joints)
                      for k, channel in enumerate(joint.channels) if channel.endswith("position")]
    values = _read_frames(source, lines, time_line + 1, n_frames, int(sum(widths)),
                          length_columns)

    skeleton = Skeleton([j.name for j in joints], [j.parent for j in joints],
                        [j.offset for j in joints],
                        {k: j.end_site for k, j in enumerate(joints) if j.end_site is not None})
    if unit is None:
        unit = _guess_unit(skeleton)
    skeleton = Skeleton(skeleton.names, skeleton.parents, skeleton.offsets * unit,
                        {k: o * unit for k, o in skeleton.end_sites.items()})
    translations = {j: _positions(values, joint, first_columns[j], n_frames) * unit
                    for j, joint in enumerate(joints)
                    if j > 0 and any(c.endswith("position") for c in joint.channels)}
    return Motion(skeleton,
                  _positions(values, joints[0], 0, n_frames) * unit,
                  _euler_to_quat(values, joints, first_columns),
                  fps=_fps_from_frame_time(frame_time), name=take_stem(path), unit=unit,
                  channel_layouts=[j.channels for j in joints], translations=translations)


def _fps_from_frame_time(frame_time):
    """``1 / frame_time`` in Hz, rounded to the nearest integer when within 0.1 % of it.

    ``Frame Time: .0083333`` gives 120.0, not 120.00048.
    """
    fps = 1.0 / frame_time
    return float(round(fps)) if abs(fps - round(fps)) < 1e-3 * fps else fps


# ---------------------------------------------------------------------------------------------
# Writing


def _format_numbers(values):
    return " ".join(f"{v:.6f}" for v in values)


def _hierarchy_lines(motion, unit):
    """The HIERARCHY section of ``motion`` as lines (depth-first with an explicit stack, so a
    chain of any depth writes)."""
    skeleton = motion.skeleton
    children = [[] for _ in range(skeleton.n_joints)]
    for j in range(1, skeleton.n_joints):
        children[skeleton.parents[j]].append(j)
    lines = ["HIERARCHY"]
    pending = [(0, 0, False)]  # (joint, depth, closing)
    while pending:
        j, depth, closing = pending.pop()
        pad = "\t" * depth
        if closing:
            if j in skeleton.end_sites:
                lines += [f"{pad}\tEnd Site", pad + "\t{",
                          f"{pad}\t\tOFFSET {_format_numbers(skeleton.end_sites[j] / unit)}",
                          pad + "\t}"]
            lines.append(pad + "}")
            continue
        channels = motion.joint_channels(j)
        lines += [f"{pad}{'ROOT' if j == 0 else 'JOINT'} {skeleton.names[j]}", pad + "{",
                  f"{pad}\tOFFSET {_format_numbers(skeleton.offsets[j] / unit)}",
                  f"{pad}\tCHANNELS {len(channels)} {' '.join(channels)}".rstrip()]
        pending.append((j, depth, True))
        pending.extend((child, depth + 1, False) for child in reversed(children[j]))
    return lines


def _euler_angles(rotations, channels):
    """``(F, R)`` degrees for the rotation channels of one joint, unwrapped along time.

    Fewer than three rotation channels: the missing axes come last in the decomposition (their
    angles are zero for rotations the channels can express). At gimbal lock scipy's choice of
    angles (third one zero) is kept silently: it gives the same rotation.
    """
    order = "".join(c[0] for c in channels if c.endswith("rotation"))
    full = order + "".join(axis for axis in "XYZ" if axis not in order)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock", category=UserWarning)
        angles = quat.to_rotation(rotations).as_euler(full, degrees=True)[:, : len(order)]
    return np.rad2deg(np.unwrap(np.deg2rad(angles), axis=0))


def _channel_values(motion, unit):
    """``(F, total channels)`` values in file order: positions in file units, angles in degrees."""
    columns = []
    for j in range(motion.skeleton.n_joints):
        channels = motion.joint_channels(j)
        if j == 0:
            position = motion.root_positions
        else:
            position = motion.translations.get(
                j, np.repeat(motion.skeleton.offsets[j][None], motion.n_frames, axis=0))
        angles = iter(_euler_angles(motion.rotations[:, j], channels).T)
        for channel in channels:
            if channel.endswith("position"):
                columns.append(position[:, _AXIS[channel[0]]] / unit)
            else:
                columns.append(next(angles))
    return np.stack(columns, axis=1) if columns else np.zeros((motion.n_frames, 0))


def joint_name_problem(name):
    """Why ``name`` cannot be a BVH joint name that reads back as itself, or None if it can:
    empty, non-printable characters (line breaks, tabs, escapes), braces, or spaces that are
    leading, trailing or doubled (the reader joins a name's words with single spaces)."""
    if not name.strip():
        return "empty"
    if not name.isprintable():
        return "has non-printable characters (line breaks, tabs, escapes)"
    if "{" in name or "}" in name:
        return "has a brace"
    if name != " ".join(name.split()):
        return "has leading, trailing or repeated spaces"
    return None


def write_bvh(path, motion):
    """Write ``motion`` to a BVH file (gzip/xz compressed if ``path`` ends in .gz/.xz).

    Lengths are written in ``motion.unit`` (metres if None), each joint with its channel layout
    (``motion.joint_channels(j)``); angles in degrees with 6 decimals, unwrapped along time.
    Reading the file back gives the same rotations (to about 1e-5 degrees) and offsets.
    Written through ``fileio.replacing`` (an existing file survives any failure).
    :class:`BVHError` naming ``path`` for what :func:`read_bvh` would not read back: a joint
    name of :func:`joint_name_problem`, a frame rate beyond ``limits``, lengths beyond
    ``limits.MAX_BVH_LENGTH`` or non-finite values.
    """
    from .fileio import replacing

    target = os.fspath(path)
    unit = motion.unit or 1.0
    for name in motion.skeleton.names:
        problem = joint_name_problem(name)
        if problem:
            raise BVHError(f"{target}: joint name {name!r} cannot be written to a BVH file: "
                           f"{problem}")
    problem = limits.fps_problem(motion.fps)
    if problem:
        raise BVHError(f"{target}: frame rate {problem}")
    lines = _hierarchy_lines(motion, unit)
    lines += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {1.0 / motion.fps:.7f}"]
    values = _channel_values(motion, unit)
    _check_writable_values(target, motion, unit, values)
    with replacing(target) as partial, \
            _opener(target)(partial, "wt", encoding="utf-8", newline="") as stream:
        stream.write("\n".join(lines) + "\n")
        np.savetxt(stream, values, fmt="%.6f", delimiter=" ")


def _check_writable_values(target, motion, unit, values):
    """BVHError unless the channel ``values`` are finite and every length (offsets, end sites,
    position channels, in file units) is within ``limits.MAX_BVH_LENGTH``."""
    if not np.all(np.isfinite(values)):
        raise BVHError(f"{target}: the motion has non-finite values")
    skeleton = motion.skeleton
    lengths = [skeleton.offsets / unit] + [o / unit for o in skeleton.end_sites.values()]
    columns = [k for k, channel in enumerate(
        c for j in range(skeleton.n_joints) for c in motion.joint_channels(j))
        if channel.endswith("position")]
    lengths.append(values[:, columns])
    largest = max(float(np.max(np.abs(v), initial=0.0)) for v in lengths)
    if not largest <= limits.MAX_BVH_LENGTH:
        raise BVHError(f"{target}: a length of {largest:g} units is beyond "
                       f"+-{limits.MAX_BVH_LENGTH:g}: not readable as BVH")

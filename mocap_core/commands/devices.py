"""Commands: ``devices list | monitor | record | decode`` (Wii Remotes over hidapi, HID captures)."""

import sys
import time
from pathlib import Path

from ..errors import DeviceError, MocapError, SensorFileError
from ..terminal import printable
from .arguments import (check_outputs, frame_rate, load_layout, non_negative_float,
                        positive_float)


def register(subparsers):
    """Add ``devices`` and its sub-commands to ``subparsers``."""
    parser = subparsers.add_parser(
        "devices", help="Wii Remotes: list, monitor, record, decode HID captures",
        description="Wii Remote + Nunchuk input over hidapi.")
    commands = parser.add_subparsers(dest="devices_command", metavar="ACTION", required=True)

    listing = commands.add_parser("list", help="list the connected remotes (path, serial, "
                                  "extension, battery)")
    listing.add_argument("--timeout", type=non_negative_float, default=3.0,
                         help="seconds to wait for the remotes' handshake (default 3)")
    listing.set_defaults(func=run_list)

    monitor = commands.add_parser("monitor", help="show live per-sensor readings and rates")
    _source_options(monitor)
    monitor.add_argument("--seconds", type=positive_float, default=None,
                         help="stop after N seconds")
    monitor.add_argument("--interval", type=positive_float, default=0.5,
                         help="seconds between printed updates (default 0.5)")
    monitor.set_defaults(func=run_monitor)

    record = commands.add_parser(
        "record", help="record the remotes (or a replayed or simulated source) to a sensor CSV",
        description="Record sensor frames to a sensor CSV as they arrive. The file is synced "
        "to the disk every 0.25 s, so a crash loses at most about that much; the take starts "
        "with the first frame that has a reading.")
    _source_options(record)
    record.add_argument("-o", "--output", type=Path, required=True,
                        help="the sensor CSV to write")
    record.add_argument("--seconds", type=positive_float, default=None,
                        help="stop after N seconds (default: until Ctrl-C or the replay's end)")
    record.add_argument("--mounts", type=Path, default=None, metavar="MOUNTS.json",
                        help="the sensors' mounts from calibrate, kept beside the take as "
                        "TAKE.mounts.json (default: those in the --assignment file, if any)")
    _force_option(record)
    record.set_defaults(func=run_record)

    decode = commands.add_parser("decode", help="decode a HID capture of one remote to a sensor CSV")
    decode.add_argument("capture", type=Path,
                        help="capture file: '<seconds> <in|out> <hex bytes>' per line")
    decode.add_argument("-o", "--output", type=Path, required=True,
                        help="the sensor CSV to write")
    decode.add_argument("--fps", type=frame_rate, default=60.0, help="frame rate (default 60)")
    _force_option(decode)
    decode.set_defaults(func=run_decode)


def _force_option(parser):
    parser.add_argument("--force", "--overwrite", dest="force", action="store_true",
                        help="replace an existing file (the old one survives until the new one "
                        "is complete)")


def _source_options(parser):
    parser.add_argument("--layout", type=Path, default=None,
                        help="sensor layout JSON (default: the 8 sensors)")
    parser.add_argument("--assignment", type=Path, default=None,
                        help="sensor assignment JSON (default: player k -> sensors 2k-2, 2k-1)")
    parser.add_argument("--capture-dir", type=Path, default=None,
                        help="also write a raw HID capture of each remote to this folder")
    parser.add_argument("--wait", type=non_negative_float, default=3.0,
                        help="seconds to wait for the remotes at start (default 3)")
    other = parser.add_mutually_exclusive_group()
    other.add_argument("--replay", type=Path, metavar="SENSORS.csv",
                       help="instead of the remotes: play this sensor CSV in real time")
    other.add_argument("--simulate", type=Path, metavar="TAKE.bvh",
                       help="instead of the remotes: the simulated sensors of this BVH take, "
                       "in real time")


def run_list(args):
    """Print the remotes found, or why none may have been found; exit status 0 either way."""
    from ..devices import hid_transport
    from ..devices.reader import WiimoteReader

    entries = hid_transport.enumerate_hid()
    remotes = hid_transport.find_remotes(entries)
    if not remotes:
        print(hid_transport.no_remotes_message(entries))
        return 0
    reader = WiimoteReader()
    with reader:
        reader.wait_ready(len(remotes[:4]), timeout=args.timeout)
        statuses = {status.serial: status for status in reader.remotes()}
    print(f"{len(remotes)} Wii Remote(s):")
    for info in remotes:
        status = statuses.get(info.serial)
        print(f"  {printable(_describe(info, status))}")
    for message in reader.errors:
        print(f"  problem: {printable(message)}")
    return 0


def _describe(info, status):
    """One line: player, path, serial, product, extension, battery."""
    if status is None:
        return f"{info.display_path}  serial {info.serial or '?'}  {info.product}  (not opened)"
    battery = "?" if status.battery is None else f"{status.battery:.0%}"
    low = " LOW" if status.battery_low else ""
    state = "" if status.settled else "  (handshake not finished)"
    return (f"player {status.slot + 1}: {info.display_path}  serial {info.serial or '?'}  "
            f"{info.product} ({info.bus})  extension {status.extension}  battery {battery}{low}"
            f"{state}")


def _source_inputs(args):
    """The files a source option reads."""
    return [args.layout, args.assignment, args.replay, args.simulate]


def _take_mounts(args, source):
    """The mounts to keep beside the take: ``--mounts``, else the calibration kept in the
    ``--assignment`` file of the remotes (None when neither has any)."""
    from ..mounts import Mounts

    if args.mounts:
        return Mounts.load(args.mounts, source.layout)
    assignment = getattr(source, "assignment", None)
    return (assignment and assignment.mounts()) or None


def _source(args):
    """The source of the options: a :class:`ReplaySource` (``--replay``), a
    :class:`SimulatedSource` (``--simulate``), else a :class:`WiiSource` with the layout,
    assignment and capture options."""
    from ..devices.assignment import SensorAssignment
    from ..devices.sources import ReplaySource, SimulatedSource, WiiSource

    layout = load_layout(args.layout)
    if args.replay or args.simulate:
        for flag in ("assignment", "capture_dir"):
            if getattr(args, flag) is not None:
                raise MocapError(f"--{flag.replace('_', '-')} applies to the remotes only, "
                                 "not to --replay or --simulate")
        if args.replay:
            return ReplaySource(args.replay, layout=layout)
        return SimulatedSource(args.simulate, layout=layout)
    if args.capture_dir is not None and args.capture_dir.exists() \
            and not args.capture_dir.is_dir():
        raise MocapError(f"{args.capture_dir}: not a folder (--capture-dir)")
    assignment = SensorAssignment.load(args.assignment, layout) if args.assignment else None
    return WiiSource(assignment=assignment, layout=layout, capture_dir=args.capture_dir)


def _wait_for_remotes(source, seconds):
    """Wait up to ``seconds`` s for the handshakes of the remotes found at start; returns the
    source's user messages."""
    from ..devices.hid_transport import find_remotes

    reader = source.reader
    found = min(len(find_remotes(reader.last_enumeration)), reader.max_remotes)
    if found:
        reader.wait_ready(found, timeout=seconds)
    return source.messages()


def run_monitor(args):
    """Print per-sensor readings, rates and staleness every ``--interval`` s."""
    source = _source(args)
    with source:
        for message in _source_messages(source, args.wait):
            print(message)
        started = time.monotonic()
        while args.seconds is None or time.monotonic() - started < args.seconds:
            print(_monitor_lines(source))
            sys.stdout.flush()
            time.sleep(args.interval)
    return 0


def _is_live(source):
    """True for the remotes, False for a replayed or simulated source."""
    from ..devices.sources import WiiSource

    return isinstance(source, WiiSource)


def _source_messages(source, seconds):
    """For the remotes, :func:`_wait_for_remotes`; nothing for a replayed or simulated source."""
    return _wait_for_remotes(source, seconds) if _is_live(source) else []


def _monitor_lines(source):
    """The per-sensor lines of one monitor update."""
    frame = source.latest_frame()
    lines = [f"t={frame.time:.2f}s frame {frame.index}" if frame else "no frames yet"]
    for index, status in enumerate(source.status()):
        values = "" if frame is None else " ".join(
            f"{v:+.3f}" for v in frame.values[3 * index:3 * index + 3])
        state = "stale" if status.stale else "ok"
        battery = "" if status.battery is None else f" battery {status.battery:.0%}"
        link = "connected" if status.connected else "not connected"
        lines.append(f"  {status.name:<16} {values:<21} g  {status.rate_hz:5.1f} Hz  {state}  "
                     f"{link}{battery}")
    return "\n".join(lines)


def run_record(args):
    """Record the source to ``--output`` until ``--seconds``, Ctrl-C or the replay's end; the
    sensors' mounts, when known, beside it."""
    from ..devices.recording import Recorder
    from ..mounts import mounts_path, save_take_mounts

    check_outputs([args.output, mounts_path(args.output)], _source_inputs(args) + [args.mounts],
                  args.force)
    source = _source(args)
    mounts = _take_mounts(args, source)
    live = _is_live(source)
    with source:
        messages = _source_messages(source, args.wait)
        if live and not source.reader.connected_count():
            raise DeviceError("nothing to record. " + " ".join(messages))
        for message in messages:
            print(message)
        recorder = Recorder(source, args.output, seconds=args.seconds, overwrite=args.force,
                            backlog=not live)
        beside = save_take_mounts(args.output, mounts)
        print(f"recording to {args.output}" + ("" if args.seconds else " (Ctrl-C to stop)")
              + (f"; its sensors' mounts are in {beside}" if beside else ""), flush=True)
        try:
            _record_until_done(recorder)
        except SensorFileError:
            if beside and not args.output.exists():  # nothing saved: no mounts of nothing
                save_take_mounts(args.output, None)
            raise
    print(f"wrote {recorder.frames_written} frames to {args.output}"
          + (f" ({recorder.frames_missed} frames missed)" if recorder.frames_missed else ""))
    return 0


def _record_until_done(recorder):
    """Run ``recorder`` until it ends or Ctrl-C; a failed write raises its SensorFileError."""
    try:
        recorder.start()
        while not recorder.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        recorder.stop()


def run_decode(args):
    """Decode a capture of one remote into a sensor CSV (columns wiimote_*, nunchuk_*)."""
    from ..devices.capture import decode_capture, read_capture
    from ..sensorfile import write_sensor_csv

    check_outputs([args.output], [args.capture], args.force)
    decoded = decode_capture(read_capture(args.capture), fps=args.fps, path=args.capture)
    write_sensor_csv(args.output, decoded.times, decoded.frames, decoded.sensor_names,
                     overwrite=True)
    counters = decoded.protocol.counters
    calibration = decoded.protocol.calibration
    print(f"wrote {len(decoded.times)} frames ({', '.join(decoded.sensor_names)}) to "
          f"{args.output}; {counters.reports} reports, {counters.garbage} skipped; "
          f"calibration from {calibration.source if calibration else 'nothing'}")
    if "nunchuk" not in decoded.sensor_names:
        print("note: the capture has no Nunchuk data, so the file has only the wiimote columns")
    return 0

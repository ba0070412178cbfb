"""Bounds on the sizes that files and options ask for, checked before anything is allocated.

A small file can declare or imply a huge allocation: a capture with one report at t = 1e9 s, a
BVH whose ``Frame Time`` makes resampling produce billions of frames, an npz member whose header
claims terabytes. Every such size is checked against these bounds first, and the error names the
file and the field.
"""

#: Frames of any one take, recording, capture or resampled motion (2**20: 4.9 h at 60 Hz).
MAX_FRAMES = 2 ** 20

#: Frame rates accepted from files and options, Hz (a frame time of 0.1 ms to 1 s).
MIN_FPS = 1.0
MAX_FPS = 10_000.0

#: Bytes of a text file read whole (BVH, also once decompressed; sensor CSV; capture): 256 MiB,
#: about 4.7 hours of a sensor CSV at 60 Hz.
MAX_TEXT_BYTES = 2 ** 28

#: Bytes of a JSON file read whole (layout, mounts, assignment, bone map): 16 MiB, a thousand
#: times a real one; parsing a larger one could take gigabytes of memory.
MAX_JSON_BYTES = 2 ** 24

#: Joints of a skeleton.
MAX_JOINTS = 4096

#: Largest magnitude of a BVH length (offsets, position channels), in file units: 1e6 mm is
#: 1 km, 1e6 m beyond any capture volume.
MAX_BVH_LENGTH = 1e6

#: Largest magnitude of a sensor reading, g (the devices saturate at 2 and 3 g; numbers near the
#: float32 limit overflow the synthesizers' distances).
MAX_READING_G = 1000.0

#: Simulated copies of a database's readings.
MAX_COPIES = 20

#: Largest magnitude of a sensor mounting offset, m.
MAX_SENSOR_OFFSET_M = 10.0

#: Longest time an option may give, s (a duration, an interval, a timeout, a half-life): 1e6 s
#: is 11.6 days (Python's sleeps and waits overflow near 1e308).
MAX_DURATION_S = 1e6

#: Longest step between two frames of a sensor recording, s: a longer one lost frames (or the
#: clock jumped); calibrate and build-db refuse it, synthesize warns.
MAX_GAP_S = 1.0

#: Largest random seed (what numpy and scikit-learn accept): seeds are 0 to 2**32 - 1.
MAX_SEED = 2 ** 32 - 1

#: Longest integer a JSON file may hold, in digits (2**64 has 20): a longer one is refused when
#: the file is parsed (``fileio.parse_json``), before Python's int-to-str limit (4300 digits)
#: or a conversion to float (309 digits) could raise.
MAX_INTEGER_DIGITS = 100

#: Longest name (sensor, bone, serial, method, ...) read from a JSON file, in characters.
MAX_NAME_CHARS = 256

#: Bytes of one array member of an npz file, once read (2 GiB), and members of one file.
MAX_ARRAY_BYTES = 2 ** 31
MAX_NPZ_MEMBERS = 10_000


def fps_problem(fps):
    """Why ``fps`` (Hz) is not an accepted frame rate, or None if it is."""
    if not MIN_FPS <= fps <= MAX_FPS:  # also false for NaN
        return f"{fps:g} Hz is outside {MIN_FPS:g} to {MAX_FPS:g} Hz"
    return None


def frames_problem(n_frames):
    """Why a motion of ``n_frames`` frames is too long, or None if it is not."""
    if n_frames > MAX_FRAMES:
        return f"{n_frames:.4g} frames, more than the limit of {MAX_FRAMES}"
    return None

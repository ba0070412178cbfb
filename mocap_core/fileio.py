"""Safe file writes: a file is written beside its target and renamed over it when complete."""

import contextlib
import os


@contextlib.contextmanager
def replacing(path):
    """Yield ``<path>.part`` to write; on success rename it over ``path``, on any error remove it.

    So a failed or interrupted write never leaves a partial file nor damages an existing one.
    """
    partial = f"{os.fspath(path)}.part"
    try:
        yield partial
        os.replace(partial, path)
    except BaseException:
        if os.path.exists(partial):
            os.remove(partial)
        raise

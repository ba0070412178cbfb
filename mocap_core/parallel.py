"""Work spread over takes: local processes (joblib) or the workers of a Dask cluster.

``build-db``, ``evaluate`` and the batch script hand every take to :func:`map_in_order`, which
yields the results in the order of the takes whichever way they are computed, so the output is
the same as one process's:

- ``jobs=1``: in this process, one take after the other;
- ``jobs=N``: N local processes (joblib's process pool; ``None``: every core this process may
  run on, :func:`available_cores`);
- ``scheduler=ADDRESS``: the workers of a running Dask distributed scheduler
  (``tcp://host:8786``; the optional extra ``pip install lowcost-mocap[cluster]``). The workers
  need this package (the same version) and reach the takes by the same paths (a shared file
  system or the same checkout on every machine).

Given ``costs`` (a number per item that its work grows with: frames, file size), the items are
handed out largest first, so that a long take does not start last and keep one worker busy
after the others are done; the results still come in item order.

The function and its items must pickle (module-level functions; ``shared`` goes with every
item to a local process, once to each Dask worker). A take that fails raises its own error here
(a :class:`~.errors.MocapError` naming the file, as in one process); a scheduler that cannot be
reached, a worker lost and a missing Dask raise one-line :class:`~.errors.MocapError` s.
"""

import os
import re
import socket

from .errors import MocapError
from .terminal import printable

#: Seconds to wait for a Dask scheduler before giving up.
CONNECT_TIMEOUT_S = 10


def available_cores():
    """The processors this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def map_in_order(function, items, jobs=1, scheduler=None, shared=None, costs=None):
    """Yield ``function(shared, item)`` for each of ``items``, in order (see the module
    docstring for ``jobs``, ``scheduler`` and ``costs``)."""
    items = list(items)
    if scheduler is not None:
        yield from _on_cluster(function, items, scheduler, shared, _largest_first(costs, items))
        return
    jobs = available_cores() if jobs is None else int(jobs)
    if jobs <= 1 or len(items) <= 1:
        for item in items:
            yield function(shared, item)
        return
    from joblib import Parallel, delayed

    order = _largest_first(costs, items)
    # max_nbytes=None: large arrays go to the workers pickled, as plain arrays; joblib would
    # otherwise hand them over as read-only np.memmap views, whose every small numpy result is a
    # memmap too (a take's synthesis measured 10-20 % slower)
    parallel = Parallel(n_jobs=min(jobs, len(items)), return_as="generator", max_nbytes=None)
    yield from _in_item_order(parallel(delayed(function)(shared, items[i]) for i in order),
                              order)


def _largest_first(costs, items):
    """The item indices ``[int]`` by decreasing cost (ties and no ``costs``: item order)."""
    if costs is None:
        return list(range(len(items)))
    costs = [float(c) for c in costs]
    if len(costs) != len(items):
        raise ValueError(f"{len(costs)} costs for {len(items)} items")
    return sorted(range(len(items)), key=lambda i: -costs[i])


def _in_item_order(results, order):
    """The ``results`` of the items ``order`` names (one each, as they come), yielded in item
    order as soon as the next one is there."""
    waiting = {}
    upcoming = 0
    for i, result in zip(order, results):
        waiting[i] = result
        while upcoming in waiting:
            yield waiting.pop(upcoming)
            upcoming += 1


def _on_cluster(function, items, address, shared, order):
    client = connect(address)
    try:
        shared_future = client.scatter(shared, broadcast=True) if shared is not None else None
        futures = client.map(function, [shared_future] * len(items), [items[i] for i in order],
                             pure=False)
        by_item = dict(zip(order, futures))
        for i in range(len(items)):
            yield _result(by_item[i], address)
    finally:
        client.close()


def connect(address):
    """A Dask distributed ``Client`` of the scheduler at ``address``; MocapError (one line) when
    the address does not parse (:func:`scheduler_address`), Dask is missing, nothing answers
    there as a Dask scheduler within :data:`CONNECT_TIMEOUT_S` s (a closed port, a server of
    another kind, one that accepts and stays silent) or the client cannot start. A client that
    failed to start is closed at once, so nothing is printed later (Dask's ``Client.__del__``
    would otherwise time out 20 s after the error)."""
    address = scheduler_address(address)
    _reach(address)
    try:
        from distributed import Client
    except ImportError:
        raise MocapError(f"--scheduler {address}: Dask distributed is not installed (pip install "
                         f"'lowcost-mocap[cluster]')") from None
    _identify_scheduler(address)
    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as error:
        _close_unstarted_client(error, Client)
        raise MocapError(f"scheduler {address}: cannot connect ({_first_line(error)})") from None


#: The schemes of Dask's network transports that ``--scheduler`` accepts.
SCHEMES = ("tcp", "tls", "ws", "wss")
#: Dask's default scheduler port, used when an address gives none.
DEFAULT_PORT = 8786
_HOST = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?")


def scheduler_address(text):
    """``text`` (``[scheme://]host[:port]``) checked and written in full, ``tcp://host:8786``;
    MocapError naming it when it is not an address a Dask client can reach: another scheme
    (:data:`SCHEMES`; ``inproc://`` is this process only), a host that is not a name, an IPv4 or
    a bracketed IPv6 address, a port outside 1 to 65535, a path or a query."""
    text = str(text)
    shown_text = printable(text if len(text) <= 80 else text[:77] + "...")

    def fail(why):
        raise MocapError(f"--scheduler {shown_text}: not a scheduler address ({why}; expected "
                         f"tcp://host:{DEFAULT_PORT})")

    scheme, separator, location = text.rpartition("://")
    scheme = scheme.lower() if separator else "tcp"
    if scheme not in SCHEMES:
        fail(f"scheme {scheme!r} is not one of {', '.join(SCHEMES)}" if scheme else "no scheme")
    if any(c in location for c in "/?#@ ") or not location.isprintable():
        fail("only host and port may follow the scheme")
    if location.startswith("["):
        host, bracket, rest = location[1:].partition("]")
        if not bracket or not _is_ipv6(host):
            fail("an IPv6 address goes in brackets: [::1]:8786")
        shown_host = f"[{host}]"
    else:
        host, colon, rest = location.partition(":")
        rest = colon + rest
        if not _HOST.fullmatch(host):
            fail("no host name" if not host else f"{host[:40]!r} is not a host name")
        shown_host = host
    port = DEFAULT_PORT
    if rest:
        digits = rest[1:]
        if not rest.startswith(":") or not digits.isdigit() or len(digits) > 5 \
                or not 1 <= int(digits) <= 65535:
            fail(f"port {rest[1:][:20]!r} is not a number from 1 to 65535")
        port = int(digits)
    return f"{scheme}://{shown_host}:{port}"


def _is_ipv6(host):
    try:
        socket.inet_pton(socket.AF_INET6, host)
    except (OSError, ValueError):
        return False
    return True


def _reach(address):
    """Open and close a TCP connection to the host and port of ``address`` (checked by
    :func:`scheduler_address`): MocapError at once for an unknown host or a closed port (Dask
    would retry until its timeout)."""
    location = address.partition("://")[2]
    host, _, port = location.rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), CONNECT_TIMEOUT_S).close()
    except socket.gaierror as error:
        raise MocapError(f"scheduler {address}: cannot connect (unknown host: "
                         f"{printable(error.strerror or error)})") from None
    except OSError as error:
        raise MocapError(f"scheduler {address}: cannot connect "
                         f"({printable(error.strerror or error)})") from None


def _identify_scheduler(address):
    """Ask the server at ``address`` who it is, within :data:`CONNECT_TIMEOUT_S` s, in an event
    loop of its own: MocapError unless a Dask scheduler answers (nothing listening, a server of
    another kind, one that never answers)."""
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    from distributed.core import rpc

    async def identity():
        async with rpc(address, timeout=CONNECT_TIMEOUT_S) as scheduler:
            return await scheduler.identity()

    try:
        with ThreadPoolExecutor(1) as pool:  # its own thread: the caller may run an event loop
            answer = pool.submit(asyncio.run, asyncio.wait_for(identity(), CONNECT_TIMEOUT_S)) \
                .result()
    except (OSError, TimeoutError, asyncio.TimeoutError, ValueError, TypeError) as error:
        raise MocapError(f"scheduler {address}: cannot connect ({_first_line(error)})") from None
    except Exception:  # the reply of a server that is not Dask's (any decoding error)
        raise MocapError(f"scheduler {address}: not a Dask scheduler (its reply is not Dask's "
                         "protocol)") from None
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise MocapError(f"scheduler {address}: not a Dask scheduler (it answered "
                         f"{printable(repr(answer)[:60])})")


def _close_unstarted_client(error, client_class):
    """Close the client whose constructor raised ``error`` (found in the traceback's frames)."""
    traceback = error.__traceback__
    while traceback is not None:
        client = traceback.tb_frame.f_locals.get("self")
        if isinstance(client, client_class):
            try:
                client.close(timeout=CONNECT_TIMEOUT_S)
            except Exception:  # closing what never started: nothing is left to say
                pass
            return
        traceback = traceback.tb_next


def _result(future, address):
    """The value of a Dask ``future``: the task's own exception if it raised one, a one-line
    MocapError when its worker was lost."""
    from distributed import KilledWorker

    try:
        return future.result()
    except KilledWorker as error:
        raise MocapError(f"scheduler {address}: a worker died on a take ({_first_line(error)})") \
            from None


def _first_line(error):
    text = str(error).strip() or type(error).__name__
    return printable(text.splitlines()[0])

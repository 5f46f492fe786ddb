"""Checking a Dask scheduler's address before a sweep creates anything (``--engine dask``).

``distributed`` itself, given an address where nothing answers, waits for ever; given one
that answers with other bytes (an HTTP server, say), it reads the first eight as a message
length and tries to allocate that much (exabytes). So before a sweep claims its ``--out``,
:func:`check_scheduler` connects with a timeout, reads the greeting every Dask server sends
first (its handshake: at most :data:`MAX_GREETING_BYTES`, framed as ``distributed`` frames
it) on a plain socket, and only then, the peer known to speak Dask's protocol, asks it
through ``distributed`` what it is: it must be a scheduler (not a worker or a nanny).
Every failure is :class:`SchedulerError`, one line.
"""

from __future__ import annotations

import asyncio
import os
import socket
import struct
import time

#: Seconds to connect and for each answer [s] (``DDMR_DASK_TIMEOUT_S`` overrides it).
CONNECT_TIMEOUT_S = float(os.environ.get("DDMR_DASK_TIMEOUT_S", "10"))
#: Largest greeting accepted [bytes]: a Dask handshake is about a hundred.
MAX_GREETING_BYTES = 1 << 20
#: Protocols checked through ``distributed`` alone (``tcp`` is checked on a socket first).
OTHER_PROTOCOLS = ("tls", "ws", "wss", "ucx", "inproc")
EXAMPLE = "tcp://HOST:PORT, e.g. tcp://10.0.0.5:8786"


class SchedulerError(ValueError):
    """An address that is not a reachable Dask scheduler: one line, ``--scheduler: ...``."""


def _fail(address: str, what: str) -> SchedulerError:
    return SchedulerError(f"--scheduler: {what} (got {address!r})")


def parse(address: str) -> tuple[str, str, str | None, int | None]:
    """``(protocol, location, host, port)`` of an address (``HOST:PORT`` is ``tcp://``);
    ``host, port`` only for tcp and tls."""
    text = address.strip()
    scheme, sep, loc = text.partition("://")
    if not sep:
        scheme, loc = "tcp", text
    scheme = scheme.lower()
    if scheme not in ("tcp", *OTHER_PROTOCOLS):
        raise _fail(address, f"unknown protocol {scheme!r}: a Dask scheduler's address is {EXAMPLE}")
    if scheme not in ("tcp", "tls"):
        if not loc:
            raise _fail(address, f"not an address: expected {EXAMPLE}")
        return scheme, loc, None, None
    if loc.startswith("["):                      # [IPv6]:PORT
        host, close, rest = loc[1:].partition("]")
        ok = bool(close) and (rest == "" or rest.startswith(":"))
        port_text = rest[1:] if rest else ""
    else:
        host, _, port_text = loc.rpartition(":") if ":" in loc else (loc, "", "")
        ok = ":" not in host
    if not ok or not host or any(c.isspace() or c in "/?#@[]" for c in host):
        raise _fail(address, f"not an address: expected {EXAMPLE}")
    if port_text == "":
        port = 8786
    elif port_text.isdigit() and 0 < int(port_text) < 65536:
        port = int(port_text)
    else:
        raise _fail(address, f"the port must be a number from 1 to 65535: expected {EXAMPLE}")
    return scheme, loc, host, port


def _read(sock: socket.socket, n: int, deadline: float) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(min(n - len(buf), 1 << 16))
        if not chunk:
            raise EOFError(bytes(buf))
        buf += chunk
    return bytes(buf)


def _shown(data: bytes) -> str:
    text = repr(data[:24])
    return text + ("..." if len(data) > 24 else "")


def _greeting(address: str, host: str, port: int, timeout: float) -> None:
    """Connect to ``host:port`` and read the handshake a Dask server sends first."""
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except socket.gaierror:
        raise _fail(address, f"unknown host {host!r}") from None
    except ConnectionRefusedError:
        raise _fail(address, "nothing listens there (connection refused): is the scheduler running?") from None
    except TimeoutError:
        raise _fail(address, f"no connection within {timeout:g} s") from None
    except OSError as exc:
        raise _fail(address, f"cannot connect: {exc.strerror or exc.__class__.__name__}") from None
    deadline = time.monotonic() + timeout
    got = b""
    try:
        with sock:
            got = _read(sock, 8, deadline)
            (total,) = struct.unpack("Q", got)
            if not 16 <= total <= MAX_GREETING_BYTES:
                raise ValueError
            body = _read(sock, total, deadline)
            got += body
            (n_frames,) = struct.unpack_from("Q", body)
            if not 1 <= n_frames <= 64 or 8 * (1 + n_frames) > total:
                raise ValueError
            lengths = struct.unpack_from(f"{n_frames}Q", body, 8)
            start = 8 * (1 + n_frames)
            if start + sum(lengths) != total:
                raise ValueError
            frames = []
            for length in lengths:
                frames.append(body[start:start + length])
                start += length
            from distributed.protocol import loads
            message = loads(frames, deserialize=False)
            if not (isinstance(message, dict) and "compression" in message and "python" in message):
                raise ValueError
    except TimeoutError:
        raise _fail(address, f"no answer within {timeout:g} s" +
                    (f" (it sent {_shown(got)})" if got else "") + ": not a Dask scheduler") from None
    except EOFError as exc:
        sent = exc.args[0] if exc.args else b""
        raise _fail(address, "it closed the connection" + (f" after {_shown(got + sent)}" if got + sent else
                                                           " without a word") + ": not a Dask scheduler") from None
    except OSError as exc:
        raise _fail(address, f"cannot read its answer: {exc.strerror or exc.__class__.__name__}") from None
    except Exception:           # other bytes than Dask's (struct, msgpack, our own checks)
        raise _fail(address, f"it answered, but not as a Dask scheduler does (it sent {_shown(got)})") from None


async def _identity(address: str, timeout: float) -> dict:
    from distributed.comm import connect
    from distributed.security import Security
    args = Security().get_connection_args("client")       # TLS settings from Dask's configuration
    comm = await asyncio.wait_for(connect(address, timeout=timeout, **args), timeout + 1)
    try:
        await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout)
        return await asyncio.wait_for(comm.read(), timeout)
    finally:
        comm.abort()


def check_scheduler(address: str, timeout: float | None = None) -> str:
    """The address, once known to be a Dask scheduler's that answers within ``timeout``
    seconds (default :data:`CONNECT_TIMEOUT_S`); else :class:`SchedulerError`."""
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    scheme, loc, host, port = parse(address)
    if scheme == "tcp":
        _greeting(address, host, port, timeout)
        address_ok = f"tcp://[{host}]:{port}" if ":" in host else f"tcp://{host}:{port}"   # the port made explicit
    else:
        address_ok = f"{scheme}://{loc}"
    try:
        info = asyncio.run(_identity(address_ok, timeout))
    except (asyncio.TimeoutError, TimeoutError):
        raise _fail(address, f"no answer within {timeout:g} s: not a Dask scheduler") from None
    except Exception as exc:
        text = str(exc).splitlines()[0][:120] if str(exc) else ""
        raise _fail(address, f"cannot talk to it as a Dask scheduler ({exc.__class__.__name__}"
                             f"{': ' + text if text else ''})") from None
    kind = info.get("type") if isinstance(info, dict) else None
    if not (isinstance(kind, str) and "Scheduler" in kind):
        what = f"a Dask {kind}" if isinstance(kind, str) else "a Dask server"
        raise _fail(address, f"{what}, not a scheduler: give the scheduler's address (`dask scheduler` prints it)")
    return address_ok


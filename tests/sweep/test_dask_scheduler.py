"""``ddmr sweep --engine dask --scheduler ADDRESS``: the address is checked, with a timeout,
before anything is created (issue 21, item 5): not an address, nothing listening, something
that never answers (a bare socket, an HTTP server), something that answers other bytes, a
Dask worker instead of the scheduler: one line each, exit 2, no sweep directory. A real
scheduler (``distributed.LocalCluster``) passes. Every server here listens on 127.0.0.1 only,
in daemon threads, and every command runs under a time bound.
"""

import http.server
import os
import socket
import threading
import time

import pytest

from ddmr.cli import main
from ddmr.sweep import scheduler as sched

BASE = "[simulation]\nduration_s = 1.0\n"
SWEEP = ('scenario = "base.toml"\nruns = 2\nseed = 3\n[parameters]\n'
         '"robot.chassis_mass_kg" = { dist = "uniform", low = 0.6, high = 0.7 }\n')
BOUND_S = 30            # no command here may take longer (a hang fails the test instead)


@pytest.fixture(autouse=True)
def short_timeout(monkeypatch):
    monkeypatch.setattr(sched, "CONNECT_TIMEOUT_S", 0.5)


def _files(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    return tmp_path / "sweep.toml"


def _bounded(fn, *args, bound: float = BOUND_S):
    """``fn(*args)`` in a daemon thread: its result (or its exception, raised here), or a
    failure after :data:`BOUND_S`."""
    out = {}

    def target():
        try:
            out["rc"] = fn(*args)
        except BaseException as exc:
            out["exc"] = exc
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(bound)
    assert not thread.is_alive(), f"still running after {bound} s: it hangs"
    if "exc" in out:
        raise out["exc"]
    return out.get("rc")


def _serve(handler) -> str:
    """A TCP server on 127.0.0.1 calling ``handler(conn)`` for each connection; its address."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)

    def loop():
        while True:
            conn, _ = srv.accept()
            threading.Thread(target=handler, args=(conn,), daemon=True).start()
    threading.Thread(target=loop, daemon=True).start()
    return f"tcp://127.0.0.1:{srv.getsockname()[1]}"


def _silent(conn):
    time.sleep(BOUND_S)
    conn.close()


def _random_bytes(conn):
    conn.sendall(b"\xff" * 8 + os.urandom(4088))     # a "length" of 2^64 - 1 first: 16 EiB
    time.sleep(BOUND_S)


@pytest.fixture
def http_server():
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    srv.daemon_threads = True
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()
    srv.server_close()


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _refused(tmp_path, capsys, address, message, *extra):
    sweep = _files(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    started = time.monotonic()
    rc = _bounded(main, ["sweep", str(sweep), "--out", str(tmp_path / "out"), *extra,
                         *(["--engine", "dask", "--scheduler", address] if address is not None else [])])
    captured = capsys.readouterr()
    assert rc == 2, captured.err
    assert captured.err.count("\n") == 1 and captured.err.startswith("ddmr: error: "), captured.err
    assert message in captured.err, captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "nothing may be created"
    assert time.monotonic() - started < 10
    return captured.err


@pytest.mark.parametrize("address, message", [
    ("not a url::", "--scheduler: not an address: expected tcp://HOST:PORT, e.g. tcp://10.0.0.5:8786 "
                    "(got 'not a url::')"),
    ("http://127.0.0.1:80", "--scheduler: unknown protocol 'http': a Dask scheduler's address is tcp://HOST:PORT"),
    ("tcp://127.0.0.1:0", "--scheduler: the port must be a number from 1 to 65535"),
    ("tcp://127.0.0.1:port", "--scheduler: the port must be a number from 1 to 65535"),
    ("tcp://[::1", "--scheduler: not an address"),
])
def test_not_an_address(tmp_path, capsys, address, message):
    _refused(tmp_path, capsys, address, message)


def test_nothing_listening(tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_free_port()}"
    _refused(tmp_path, capsys, address, f"--scheduler: nothing listens there (connection refused): is the "
                                        f"scheduler running? (got {address!r})")


def test_a_socket_that_never_answers(tmp_path, capsys):
    address = _serve(_silent)
    _refused(tmp_path, capsys, address, f"--scheduler: no answer within 0.5 s: not a Dask scheduler (got {address!r})")


def test_an_http_server(tmp_path, capsys, http_server):
    _refused(tmp_path, capsys, http_server, "--scheduler: no answer within 0.5 s: not a Dask scheduler "
                                            f"(got {http_server!r})")


def test_a_server_that_sends_other_bytes(tmp_path, capsys):
    address = _serve(_random_bytes)
    _refused(tmp_path, capsys, address, "--scheduler: it answered, but not as a Dask scheduler does "
                                        r"(it sent b'\xff\xff\xff\xff\xff\xff\xff\xff')")


def test_a_server_that_closes_at_once(tmp_path, capsys):
    address = _serve(lambda conn: conn.close())
    _refused(tmp_path, capsys, address, "--scheduler: it closed the connection without a word: not a Dask scheduler")


def test_the_timeout_is_set_from_the_environment(monkeypatch):
    import importlib
    monkeypatch.setenv("DDMR_DASK_TIMEOUT_S", "2.5")
    try:
        assert importlib.reload(sched).CONNECT_TIMEOUT_S == 2.5
    finally:
        monkeypatch.delenv("DDMR_DASK_TIMEOUT_S")
        importlib.reload(sched)


def test_scheduler_without_the_dask_engine_is_an_error(tmp_path, capsys):
    sweep = _files(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:8786"]) == 2
    err = capsys.readouterr().err
    assert err == ("ddmr: error: --scheduler: only with --engine dask (the local engine runs on this machine's "
                   "cores) (got 'tcp://127.0.0.1:8786')\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_real_scheduler_passes_and_a_worker_does_not(tmp_path, capsys):
    distributed = pytest.importorskip("dask.distributed")
    sweep = _files(tmp_path)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://",
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert _bounded(sched.check_scheduler, address, 5.0) == address
        assert _bounded(sched.check_scheduler, address.removeprefix("tcp://"), 5.0) == address   # HOST:PORT
        worker = next(iter(cluster.workers.values())).address
        with pytest.raises(sched.SchedulerError, match=r"^--scheduler: a Dask Worker, not a scheduler: give the "
                                                       r"scheduler's address"):
            _bounded(sched.check_scheduler, worker, 5.0)
        sched.CONNECT_TIMEOUT_S = 5.0          # (restored by the fixture)
        # (a first run on a machine may compile the batch kernels: minutes on 2 cores)
        assert _bounded(main, ["sweep", str(sweep), "--out", str(tmp_path / "out"),
                               "--engine", "dask", "--scheduler", address], bound=600) == 0, capsys.readouterr().err
    assert (tmp_path / "out" / "runs.csv").read_text().count("\n") == 1 + 2 * 2     # 2 draws x 2 loops


def test_an_in_process_scheduler_passes():
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        assert _bounded(sched.check_scheduler, cluster.scheduler_address, 5.0) == cluster.scheduler_address

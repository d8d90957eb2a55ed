"""One warm `pantry` for the tests that run the command line.

A cold `pantry` pays for Hydra, torch and pyarrow imports and Hydra's plugin scan
on every start: about 3 s on a quiet core, minutes under load, and the suite runs
the command dozens of times. Here one server per test process loads the installed
console script's entry point (`importlib.metadata`, the function the `pantry` script
calls) and everything its stages import, once, then forks a fresh process per call.
Each call is still a process of its own, with its own arguments, working
directory, environment, standard streams, exit status and pid (a test may kill it);
it only skips the start-up.

Protocol, over a Unix socket: the client sends one JSON request (argv, cwd, env)
together with its three standard-stream descriptors (SCM_RIGHTS). The server forks a
supervisor, which forks the worker, sends back the worker's pid and then its wait
status, and exits. The server has no threads and runs no pantry code itself, so
every fork starts from the same state: only imports.

`python -I -S tests/warm.py call SOCKET ARGS...` is the client as a command: a
`pantry` shim on PATH for tools that run `pantry` themselves (bash completion, dvc).
This file imports only the standard library, so the shim starts in milliseconds.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
import select
import signal
import socket
import struct
import sys
import tempfile
import time
import traceback

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# What a stage's run imports, loaded before the first fork (modules missing here are skipped).
PRELOAD = (
    "numpy",
    "torch",
    "pyarrow",
    "pyarrow.parquet",
    "hydra",
    "omegaconf",
    "pantry.cli.app",
    "pantry.cli.sweep",
    "pantry.cli.stage_help",
    "pantry.dataset",
    "pantry.train",
    "pantry.evaluate",
    "pantry.rollout.runner",
    "pantry.report",
    "pantry.reproduce.protocol",
)
# Environment variables read while the interpreter starts: a call that sets them differently
# than the server was started with cannot be served warm and runs the real script instead.
START_UP_VARIABLES = ("PYTHONPATH", "PYTHONHASHSEED", "PYTHONHOME", "PYTHONSAFEPATH", "PYTHONNOUSERSITE")


# ---------------------------------------------------------------------------------------------
# wire format: one JSON message per direction at a time, length-prefixed


def _send(conn: socket.socket, message: object, fds: list[int] = ()) -> None:
    data = json.dumps(message).encode()
    payload = struct.pack("!I", len(data)) + data
    if fds:
        socket.send_fds(conn, [payload], list(fds))
    else:
        conn.sendall(payload)


def _receive_exactly(conn: socket.socket, count: int) -> bytes:
    chunks = b""
    while len(chunks) < count:
        chunk = conn.recv(count - len(chunks))
        if not chunk:
            raise ConnectionError("the warm pantry server closed the connection")
        chunks += chunk
    return chunks


def _receive(conn: socket.socket, with_fds: int = 0) -> tuple[object, list[int]]:
    fds: list[int] = []
    if with_fds:
        head, fds, _, _ = socket.recv_fds(conn, 4, with_fds)
        head += _receive_exactly(conn, 4 - len(head)) if len(head) < 4 else b""
    else:
        head = _receive_exactly(conn, 4)
    (size,) = struct.unpack("!I", head)
    return json.loads(_receive_exactly(conn, size)), fds


# ---------------------------------------------------------------------------------------------
# server

FORK_PATIENCE = 600.0  # seconds a fork keeps being retried while the machine has no process to spare


def _fork() -> int:
    """`os.fork()`, retried while the kernel answers EAGAIN (a machine out of processes for a
    moment, as a shell's `fork: retry` does), so that a busy machine slows calls, not fails them."""
    delay, waited = 0.05, 0.0
    while True:
        try:
            return os.fork()
        except BlockingIOError:
            if waited >= FORK_PATIENCE:
                raise
            time.sleep(delay)
            waited += delay
            delay = min(2 * delay, 2.0)


def _exit_code(code: object) -> int:
    """What `sys.exit(code)` makes of `code` as an exit status."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


def _worker(main, request: dict, fds: list[int]) -> None:
    """The forked call: the request's streams, cwd, environment and argv, then `main`; never returns."""
    code = 1
    try:
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        sys.argv = [request["script"], *request["argv"]]
        try:
            code = _exit_code(main())  # the console script: sys.exit(main())
        except SystemExit as done:
            code = _exit_code(done.code)
        except BaseException:
            traceback.print_exc()
            code = 1
        # what interpreter shutdown does: wait for threads, run atexit, flush
        import threading

        shutdown = getattr(threading, "_shutdown", None)
        if shutdown is not None:
            shutdown()
        atexit._run_exitfuncs()
    except BaseException:
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)


def _supervise(main, conn: socket.socket, request: dict, fds: list[int]) -> None:
    """Fork the worker, report its pid and then its wait status; never returns."""
    try:
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        try:
            pid = _fork()
        except OSError as err:
            _send(conn, {"error": f"could not start the call: {err}"})
            raise
        if pid == 0:
            conn.close()
            _worker(main, request, fds)
        for fd in fds:
            os.close(fd)
        _send(conn, {"pid": pid})
        _, status = os.waitpid(pid, 0)
        _send(conn, {"status": status})
    finally:
        os._exit(0)


def serve(path: str) -> None:
    """Load pantry's entry point, then fork one process per request on socket `path` until
    stdin closes (the test process that started the server has gone)."""
    import importlib
    import importlib.metadata

    (entry,) = importlib.metadata.entry_points(group="console_scripts", name="pantry")
    main = entry.load()
    for name in PRELOAD:
        with contextlib.suppress(ImportError):
            importlib.import_module(name)
    try:  # Hydra's scan of its plugins (the launchers): once here, not once per call
        from hydra.core.plugins import Plugins

        Plugins.instance()
    except Exception:
        pass
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(64)
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # supervisors are reaped by the kernel
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    while True:
        readable, _, _ = select.select([listener, sys.stdin], [], [])
        if sys.stdin in readable and not os.read(sys.stdin.fileno(), 1):
            return
        if listener not in readable:
            continue
        conn, _ = listener.accept()
        try:
            request, fds = _receive(conn, with_fds=3)
        except (ConnectionError, OSError, ValueError):
            conn.close()
            continue
        try:
            if _fork() == 0:
                listener.close()
                _supervise(main, conn, request, fds)
        except OSError as err:  # the server stays up; this call fails with the reason
            with contextlib.suppress(OSError):
                _send(conn, {"error": f"could not start the call: {err}"})
        for fd in fds:
            os.close(fd)
        conn.close()


# ---------------------------------------------------------------------------------------------
# client


def _script() -> str:
    """The installed `pantry` console script beside this interpreter."""
    return os.path.join(os.path.dirname(sys.executable), "pantry")


class Call:
    """One forked `pantry` call: `pid` to signal it, `wait()` for its exit status."""

    def __init__(self, conn: socket.socket, pid: int) -> None:
        self.conn, self.pid, self.returncode = conn, pid, None

    def wait(self) -> int:
        if self.returncode is None:
            try:
                (reply, _) = _receive(self.conn)
            finally:
                self.conn.close()
            status = reply["status"]
            self.returncode = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
        return self.returncode


def call(path: str, argv: list[str], cwd: str, env: dict, fds: tuple[int, int, int]) -> Call:
    """Start `pantry argv` in the server at socket `path` with these streams; returns at once."""
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    conn.connect(path)
    request = {"argv": list(argv), "cwd": str(cwd), "env": dict(env), "script": _script()}
    _send(conn, request, list(fds))
    (reply, _) = _receive(conn)
    if "error" in reply:
        conn.close()
        raise RuntimeError(f"warm pantry: {reply['error']}")
    return Call(conn, reply["pid"])


class WarmPantry:
    """The test process's server (started on first use, stopped when the process exits)."""

    def __init__(self) -> None:
        self.server = None
        self.folder = None

    @property
    def socket_path(self) -> str:
        if self.server is not None and self.server.poll() is not None:  # it died: start another
            self._stop()
        if self.server is None:
            self._start()
        return os.path.join(self.folder, "socket")

    def _start(self) -> None:
        import subprocess

        self.folder = tempfile.mkdtemp(prefix="pantry-warm-")
        log = open(os.path.join(self.folder, "server.log"), "w+")  # noqa: SIM115 (kept for errors)
        self.server = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "serve", os.path.join(self.folder, "socket")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=log,
            cwd=ROOT,
            text=True,
        )
        if self.server.stdout.readline().strip() != "ready":  # no timeout: it is ready or it died
            self.server.wait()
            log.seek(0)
            raise RuntimeError(f"the warm pantry server did not start:\n{log.read()[-3000:]}")
        atexit.register(self._stop)

    def _stop(self) -> None:
        import shutil

        if self.server is not None:
            with contextlib.suppress(OSError):
                self.server.stdin.close()  # the server's cue to exit
            self.server.wait()
            shutil.rmtree(self.folder, ignore_errors=True)
            self.server = None

    def shim(self) -> str:
        """A folder holding a `pantry` command that runs in this server, to put first on PATH."""
        folder = os.path.join(os.path.dirname(self.socket_path), "bin")
        command = os.path.join(folder, "pantry")
        if not os.path.exists(command):
            os.makedirs(folder, exist_ok=True)
            with open(command, "w") as f:
                f.write(
                    f"#!/bin/sh\nexec {sys.executable!r} -I -S {os.path.abspath(__file__)!r} call "
                    f'{self.socket_path!r} "$@"\n'
                )
            os.chmod(command, 0o755)
        return folder

    def start(self, *args: str, cwd=ROOT, env: dict | None = None, stdout=None, stderr=None) -> Call:
        """`pantry args` started in the server with these streams (files; None: /dev/null)."""
        env = dict(os.environ if env is None else env)
        with open(os.devnull, "r+b") as null:
            fds = (null.fileno(), (stdout or null).fileno(), (stderr or null).fileno())
            return call(self.socket_path, list(args), str(cwd), env, fds)

    def run(self, *args: str, cwd=ROOT, env: dict | None = None):
        """`subprocess.run(["pantry", *args], capture_output=True, text=True)`, warm.

        A call whose environment changes what the interpreter reads at start-up
        (PYTHONPATH, ...) runs the real script, cold."""
        import subprocess

        env = dict(os.environ if env is None else env)
        if any(env.get(k) != os.environ.get(k) for k in START_UP_VARIABLES):
            return subprocess.run([_script(), *args], cwd=cwd, env=env, capture_output=True, text=True)
        with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
            code = self.start(*args, cwd=cwd, env=env, stdout=out, stderr=err).wait()
            out.seek(0)
            err.seek(0)
            stdout, stderr = out.read().decode(), err.read().decode()
        return subprocess.CompletedProcess(["pantry", *args], code, stdout, stderr)


WARM = WarmPantry()


def pantry(*args: str, cwd=ROOT, env: dict | None = None):
    """Run `pantry args` (warm) and return its CompletedProcess (text stdout and stderr)."""
    return WARM.run(*args, cwd=cwd, env=env)


def _shim_main(path: str, argv: list[str]) -> None:
    """`pantry` as a command that runs in the server: exits as the call did (or dies of its signal)."""
    code = call(path, argv, os.getcwd(), dict(os.environ), (0, 1, 2)).wait()
    if code < 0:
        signal.signal(-code, signal.SIG_DFL)
        os.kill(os.getpid(), -code)
    sys.exit(code)


if __name__ == "__main__":
    if sys.argv[1] == "serve":
        serve(sys.argv[2])
    elif sys.argv[1] == "call":
        _shim_main(sys.argv[2], sys.argv[3:])
    else:
        sys.exit(f"usage: {sys.argv[0]} serve SOCKET | call SOCKET ARGS...")

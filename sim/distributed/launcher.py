"""Start and supervise the OS processes of a distributed run; leave no orphan on any exit path.

API::

    with ProcessGroup() as group:                       # the parent (mps run)
        group.start("ugv1", ["-m", "sim.distributed.agent_node", "--name", "ugv1", ...])
        ...
        group.alive("ugv1")                            # True while its process runs
        group.kill("ugv1", signal.SIGKILL)             # fault injection (tests)
    # leaving the block (normally, by an exception, or by KeyboardInterrupt from models.signals)
    # ends every child: SIGTERM to its process group, SIGKILL to what is left after ``grace_s``

    guard_parent()                                       # first line of every child's main

Rules (docs/distributed.md "Processes"):

1. Each child runs ``sys.executable`` in its own session (``start_new_session``): a Ctrl-C in the
   terminal reaches only the parent, which then ends the children itself, in order, once.
2. A child's stdin is a pipe from the parent that carries nothing. :func:`guard_parent` in the
   child (a) asks the kernel for SIGKILL when the parent dies (Linux ``PR_SET_PDEATHSIG``) and
   (b) watches the pipe in a daemon thread: end-of-file means the parent is gone (even a parent
   killed by SIGKILL closes it), and the child ends itself. Either alone would leave no orphan
   on Linux; the pipe also covers the parent's death between ``fork`` and the ``prctl``.
3. The parent's ``close`` is idempotent and also registered with :mod:`atexit`, so an interpreter
   that exits without leaving the ``with`` block (``sys.exit`` in a callback) still ends them.
4. Nothing a run leaves on disk outlives it: with ``capture=True`` a child's log is an anonymous
   file (:func:`anonymous_file`: no name in any folder, freed by the kernel when the last process
   holding it ends, SIGKILL included), read back with :meth:`ProcessGroup.log_tail`; the parent
   hands the children their setup the same way (``pass_fds``, sim.distributed.session).

Children must be started from the main thread: ``PR_SET_PDEATHSIG`` fires when the *thread* that
forked the child ends.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from models.errors import RunError

PARENT_ENV = "MPS_PARENT_PID"
"""Environment variable naming the parent's pid in every child (guard_parent checks it)."""
_PR_SET_PDEATHSIG = 1
_SELF_EXIT_S = 3.0
"""Seconds a child whose parent died gives its own SIGTERM handling before it exits hard."""


@dataclass
class Child:
    """One started process: its name, argv (after the interpreter) and Popen handle."""

    name: str
    argv: list[str]
    proc: subprocess.Popen

    @property
    def pid(self) -> int:
        """The OS process id."""
        return self.proc.pid


class ProcessGroup:
    """The children of one distributed run (module docstring, rules 1-3).

    Args:
        grace_s: seconds between SIGTERM and SIGKILL when the group closes.
        log_dir: where each child's stdout and stderr go (``<name>.log``); None = inherit the
            parent's stderr and drop stdout, unless ``capture``.
        capture: without ``log_dir``, each child's stdout and stderr go into an anonymous file
            (rule 4), read with :meth:`log_tail`.
        env: extra environment variables for every child.
    """

    def __init__(
        self,
        *,
        grace_s: float = 3.0,
        log_dir: Path | None = None,
        capture: bool = False,
        env: dict[str, str] | None = None,
    ) -> None:
        self.grace_s = float(grace_s)
        self.log_dir = log_dir
        self.capture = capture
        self.env = dict(env or {})
        self.children: dict[str, Child] = {}
        self._closed = False
        self._logs: dict[str, Any] = {}
        atexit.register(self.close)

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def start(self, name: str, argv: Sequence[str], *, pass_fds: Sequence[int] = ()) -> Child:
        """Start ``sys.executable *argv`` as child ``name`` (RunError if the name is taken or it fails).

        ``pass_fds``: file descriptors the child inherits under the same numbers.
        """
        if self._closed:
            raise RunError(f"launcher: cannot start {name!r}: the process group is closed")
        if name in self.children:
            raise RunError(f"launcher: a child named {name!r} already runs")
        env = {**os.environ, **self.env, PARENT_ENV: str(os.getpid())}
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
        out: Any = subprocess.DEVNULL
        err: Any = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            fh = open(self.log_dir / f"{name}.log", "w+b")  # closed in close()
        elif self.capture:
            fh = anonymous_file()
        if self.log_dir is not None or self.capture:
            self._logs[name] = fh
            out = err = fh
        try:
            proc = subprocess.Popen(
                [sys.executable, *argv],
                stdin=subprocess.PIPE,
                stdout=out,
                stderr=err,
                env=env,
                start_new_session=True,
                close_fds=True,
                pass_fds=tuple(pass_fds),
            )
        except OSError as exc:
            raise RunError(f"launcher: could not start {name!r} ({sys.executable}): {exc}") from exc
        child = Child(name, list(argv), proc)
        self.children[name] = child
        return child

    def pid(self, name: str) -> int:
        """The OS process id of child ``name``."""
        return self.children[name].pid

    def pids(self) -> dict[str, int]:
        """Name -> pid of every child started."""
        return {n: c.pid for n, c in self.children.items()}

    def alive(self, name: str) -> bool:
        """True while child ``name`` runs."""
        return self.children[name].proc.poll() is None

    def exit_codes(self) -> dict[str, int | None]:
        """Name -> return code (None while it runs; negative: the signal that ended it)."""
        return {n: c.proc.poll() for n, c in self.children.items()}

    def log_tail(self, name: str, lines: int = 1) -> list[str]:
        """The last ``lines`` lines child ``name`` wrote to its log (none without a log)."""
        fh = self._logs.get(name)
        if fh is None:
            return []
        try:
            size = os.fstat(fh.fileno()).st_size
            data = os.pread(fh.fileno(), min(size, 65536), max(0, size - 65536))
        except (OSError, ValueError):  # closed already
            return []
        return data.decode(errors="replace").strip().splitlines()[-lines:] if lines > 0 else []

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send ``sig`` to child ``name``'s process group (fault injection; no error if it has ended)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.children[name].pid, sig)

    def close(self) -> None:
        """End every child: close its pipe, SIGTERM, wait up to ``grace_s``, SIGKILL the rest; reap all."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            atexit.unregister(self.close)
        live = [c for c in self.children.values() if c.proc.poll() is None]
        for c in self.children.values():
            with contextlib.suppress(OSError, ValueError):
                if c.proc.stdin is not None:
                    c.proc.stdin.close()
        for c in live:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(c.pid, signal.SIGTERM)
        deadline = time.monotonic() + self.grace_s
        for c in live:
            with contextlib.suppress(subprocess.TimeoutExpired):
                c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        for c in self.children.values():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(c.pid, signal.SIGKILL)  # the child and anything it started
            with contextlib.suppress(subprocess.TimeoutExpired):
                c.proc.wait(timeout=5.0)
        for fh in self._logs.values():
            with contextlib.suppress(OSError):
                fh.close()


def anonymous_file() -> Any:
    """A read-write binary file with no name in any folder (rule 4): ``tempfile.TemporaryFile``.

    On Linux it is opened with ``O_TMPFILE`` (never linked) or unlinked at once; the kernel frees
    it when the last descriptor on it closes, whatever ends the processes that hold it.
    """
    return tempfile.TemporaryFile()


def guard_parent() -> None:
    """In a child: end this process when its parent dies (module docstring, rule 2).

    Does nothing outside a :class:`ProcessGroup` child (no ``MPS_PARENT_PID``), so the entry point
    also runs by hand.
    """
    want = os.environ.get(PARENT_ENV)
    if want is None:
        return
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if str(os.getppid()) != want:  # the parent died before the prctl took effect
        os._exit(1)
    stdin = sys.stdin.buffer if sys.stdin is not None else None
    if stdin is None:
        return

    def watch() -> None:
        with contextlib.suppress(OSError, ValueError):
            while stdin.read(4096):
                pass
        # end of file: the parent closed the pipe (it is ending us) or died; end cleanly, then hard
        with contextlib.suppress(ProcessLookupError):
            os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(_SELF_EXIT_S)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def process_gone(pid: int) -> bool:
    """True when process ``pid`` no longer runs: absent, or a zombie awaiting its reaper (Linux /proc)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")

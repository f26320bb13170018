"""One way to run rclpy nodes in this project: start-up, spinning and a clean shutdown.

    from rope_sim.adapters.ros import spin

    with spin.RosProcess(sys.argv) as ros:   # SIGINT/SIGTERM held from here until spinning
        node = MyNode()                      # a constructor is never cut short by a signal
        ros.spin(node)                       # this thread, until a signal or rclpy.shutdown
    # leaving: spin threads joined, executor shut down, nodes destroyed, rclpy.try_shutdown(),
    # signal handlers and mask restored; exit status 0 on a signal

A node whose main thread has other work (a keyboard loop) spins in the background instead:
``ros.start(node)``, then poll ``ros.stopping`` (set by SIGINT/SIGTERM or ``ros.request_stop()``).

Why a Python-level signal handler and not rclpy's own (``SignalHandlerOptions.NO``): rclpy's hand
the signal to a native thread that triggers every executor's guard condition and shuts the context
down while the main thread is already tearing down; a signal held during start-up and delivered
when spinning began let that thread touch a guard condition ``executor.shutdown()`` had just
destroyed (SIGSEGV, about 1 signalled start in 100). A Python handler runs on the main thread
between bytecodes and only sets a flag, so nothing touches ROS objects concurrently with the
teardown; the spin loop sees the flag within :data:`SPIN_STEP_S`.

A teardown that hangs: rclpy and Fast DDS can, rarely, deadlock while tearing down (ros2/rclpy#456,
#944), and a process that ignores Ctrl-C is worse than one that ends badly. So leaving a RosProcess,
and the interpreter's exit after one, run under a deadline (:data:`SHUTDOWN_DEADLINE_S`): past it,
``faulthandler`` prints every thread's stack to stderr (where it hung) and ends the process with
status 1. faulthandler's timer is a native thread, so it fires even while a stuck call holds the GIL.

Executors: :data:`DEFAULT_EXECUTOR` ("events", rclpy's ``EventsExecutor``) or "single"
(``SingleThreadedExecutor``); either runs every callback of the process on one thread, so timers,
subscriptions, services and parameter changes never run concurrently. See docs/ros.md for
the measurement behind the default.
"""
from __future__ import annotations

import atexit
import faulthandler
import os
import signal
import threading
from typing import Iterable

__all__ = ["DEFAULT_EXECUTOR", "EXECUTORS", "SHUTDOWN_DEADLINE_S", "SPIN_STEP_S", "STOP_SIGNALS", "make_executor",
           "RosProcess"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
SPIN_STEP_S = 0.1  # s: longest single wait of the spin loop, so a stop request is seen this soon
EXECUTORS = ("events", "single")
DEFAULT_EXECUTOR = "events"
EXECUTOR_ENV = "ROPE_SIM_EXECUTOR"  # overrides the default (for measuring one against the other)
# s: the longest a teardown may take (the spin thread's join and the executor's shutdown may take 6)
SHUTDOWN_DEADLINE_S = 10.0


def make_executor(kind: str | None = None, context=None):
    """A new executor of ``kind`` ('events' or 'single'; None: $ROPE_SIM_EXECUTOR or the default)."""
    kind = kind or os.environ.get(EXECUTOR_ENV) or DEFAULT_EXECUTOR
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}; expected one of {', '.join(EXECUTORS)}")


def _as_list(node_or_nodes) -> list:
    if isinstance(node_or_nodes, Iterable):
        return list(node_or_nodes)
    return [node_or_nodes]


class RosProcess:
    """Context manager owning rclpy's lifetime for one process; see the module docstring.

    ``args`` are passed to ``rclpy.init`` (``--ros-args`` ...). ``logger`` (optional) reports
    malformed requests that made rclpy raise inside a callback; they are dropped, never fatal.
    ``signals`` are the ones that stop the process (a terminal teleop adds SIGHUP); ``signum``
    holds the one that did. A main thread with its own loop (``start()``) sees them through
    ``stopping`` after its next wait: wait at most SPIN_STEP_S, or wake on ``signal.set_wakeup_fd``.
    """

    def __init__(self, args: list[str] | None = None, *, logger=None,
                 signals: tuple = STOP_SIGNALS):
        self.args = args
        self.logger = logger
        self.signals = tuple(signals)
        self.signum: int | None = None
        self._stop = threading.Event()
        self._nodes: list = []
        self._executor = None
        self._thread: threading.Thread | None = None
        self._old_handlers: dict = {}
        # Held from construction: create the RosProcess first thing in main(), before the heavy
        # imports, and a signal during start-up waits for spin() instead of leaving a traceback.
        # Threads started from now on (DDS, rclpy) inherit the mask.
        self._old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, self.signals)
        if not faulthandler.is_enabled():  # a fatal signal (SIGSEGV, SIGABRT) prints every thread's stack
            try:
                faulthandler.enable()
            except (AttributeError, OSError, RuntimeError, ValueError):  # stderr without a file descriptor
                pass

    # --- lifetime -------------------------------------------------------------------------------
    def __enter__(self) -> "RosProcess":
        for signum in self.signals:
            self._old_handlers[signum] = signal.signal(signum, self._on_signal)
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        rclpy.init(args=self.args, signal_handler_options=SignalHandlerOptions.NO)
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        import rclpy
        from rclpy.executors import ExternalShutdownException

        signal.pthread_sigmask(signal.SIG_BLOCK, self.signals)  # a second Ctrl-C waits too
        self._stop.set()
        watched = arm_deadline(SHUTDOWN_DEADLINE_S)
        try:
            if self._thread is not None:
                self._thread.join(timeout=5.0)  # before the executor and the context go away
            if self._executor is not None:
                self._executor.shutdown(timeout_sec=1.0)
            for node in self._nodes:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            if watched:
                faulthandler.cancel_dump_traceback_later()
                _watch_interpreter_exit()
            for signum, handler in self._old_handlers.items():
                signal.signal(signum, handler)
            self._old_handlers.clear()
            if not (signal.sigpending() & set(self.signals)):  # a pending signal dies with us
                signal.pthread_sigmask(signal.SIG_SETMASK, self._old_mask)
        if exc_type in (KeyboardInterrupt, ExternalShutdownException):
            return True
        # Someone else shut the context down (rclpy.shutdown): a callback running just then fails
        # on its next publish (RCLError: context is invalid). That is the shutdown, not an error.
        return exc_type is not None and issubclass(exc_type, Exception) and not _context_ok()

    # --- stopping -------------------------------------------------------------------------------
    def _on_signal(self, signum, frame) -> None:
        self.signum = signum  # no exception: a callback running now finishes, then the loop ends
        self._stop.set()

    def request_stop(self) -> None:
        """End spin() (or the background spin) within SPIN_STEP_S; safe from any thread."""
        self._stop.set()

    @property
    def stopping(self) -> bool:
        """True once a signal or request_stop() asked the process to end."""
        return self._stop.is_set()

    # --- spinning -------------------------------------------------------------------------------
    def own(self, node):
        """Destroy ``node`` on leaving even if it is never spun (a later constructor failed)."""
        if not any(n is node for n in self._nodes):
            self._nodes.append(node)
        return node

    def _add(self, node_or_nodes, executor):
        if self._executor is not None:
            raise RuntimeError("RosProcess spins one executor; add every node in one call")
        self._executor = executor if executor is not None else make_executor()
        for node in _as_list(node_or_nodes):
            self.own(node)
            self._executor.add_node(node)

    def spin(self, node_or_nodes, *, executor=None) -> None:
        """Spin on this thread until a signal, request_stop() or rclpy.shutdown()."""
        self._add(node_or_nodes, executor)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, self.signals)  # a pending signal lands here
        self._loop()

    def start(self, node_or_nodes, *, executor=None) -> None:
        """Spin in a background thread (joined on leaving the ``with``); signals go to this one."""
        self._add(node_or_nodes, executor)
        self._thread = threading.Thread(target=self._loop, name="ros_spin", daemon=True)
        self._thread.start()
        signal.pthread_sigmask(signal.SIG_UNBLOCK, self.signals)

    def _loop(self) -> None:
        try:
            self._spin_until_stopped()
        finally:
            self._stop.set()  # however the loop ended, a main thread polling ``stopping`` ends too

    def _spin_until_stopped(self) -> None:
        import rclpy

        executor = self._executor
        while rclpy.ok() and not self._stop.is_set():
            try:
                executor.spin_once(timeout_sec=SPIN_STEP_S)
            except (ValueError, TypeError) as exc:
                # A malformed request (a SetParameters value of an unknown type) raises inside rclpy.
                if not rclpy.ok():
                    return
                if self.logger is not None:
                    self.logger.error(f"dropped a malformed request: {exc}", throttle_duration_sec=2.0)
            except Exception:
                if not rclpy.ok():  # the context went away under a running callback: shutdown
                    return
                raise


def arm_deadline(seconds: float) -> bool:
    """End the process with status 1, every thread's stack on stderr, unless this is cancelled
    (``faulthandler.cancel_dump_traceback_later``) within ``seconds``. False when stderr has no
    file descriptor to write to (then nothing is armed). faulthandler keeps one such timer per
    process: this replaces any other."""
    import sys

    try:
        faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)
    except (AttributeError, OSError, RuntimeError, ValueError):  # (io.UnsupportedOperation too)
        return False
    return True


_EXIT_WATCHED = []


def _watch_interpreter_exit() -> None:
    """Once per process: the interpreter's exit (the finalizers of rclpy's and DDS's objects) runs
    under the deadline too. atexit runs before the modules are torn down."""
    if not _EXIT_WATCHED:
        _EXIT_WATCHED.append(True)
        atexit.register(arm_deadline, SHUTDOWN_DEADLINE_S)


def _context_ok() -> bool:
    import rclpy

    return rclpy.ok()

"""The ``sim`` executable: the physics node ``/world`` and the rope node ``/rope`` in one process.

    sim                                                   # or: python -m rope_sim.sim
    sim --ros-args --params-file config/rope_sim.yaml -p gravity:=5.0 -p rope.type:=rigid

The two nodes are composed in one process and share one World (the rope's bodies live in the
avatar's pymunk space); one SingleThreadedExecutor runs every callback, so the timer, the
subscriptions, the services and parameter changes never run concurrently. SIGINT / SIGTERM shut
down cleanly (exit status 0): the sim's own handlers (rclpy's are off) only ask the spin loop to
stop, so the shutdown runs on the main thread, in order. An invalid parameter value or a level
that does not load at start is reported on stderr and exits with status 2. See docs/readme/ros.md.
"""
from __future__ import annotations

import signal
import sys

_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
USAGE = __doc__.split("\n\n")[1] + "\n"


def _log_error(text: str) -> None:
    sys.stderr.write(f"[sim] error: {text}\n")
    sys.stderr.flush()


def main(argv: list[str] | None = None) -> int:
    from rope_sim.adapters.ros_env import ensure_loopback_env

    args = list(sys.argv if argv is None else argv)
    ros_start = args.index("--ros-args") if "--ros-args" in args else len(args)
    if any(a in ("-h", "--help") for a in args[1:ros_start]):
        sys.stdout.write("usage:\n" + USAGE)
        return 0
    ensure_loopback_env()  # before rclpy.init: DDS discovery stays on this host by default
    # SIGINT/SIGTERM wait while the process starts (imports, DDS threads, nodes, executor) and
    # arrive once it spins, where they end it cleanly: a signal in the middle of a constructor
    # would leave a half-built object and a traceback. Threads started now inherit the mask.
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        return _run(args)
    finally:
        if not (signal.sigpending() & _STOP_SIGNALS):  # a signal still pending dies with the process
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)


class _StopRequest:
    """Python-level SIGINT/SIGTERM handler: it records the signal and the spin loop ends on it.

    rclpy's own handlers are not installed (``SignalHandlerOptions.NO``). They hand the signal to a
    native thread of rclpy that triggers every executor's SIGINT guard condition and shuts the
    context down while the main thread, woken by KeyboardInterrupt, is already tearing down: a
    signal that arrived during start-up (held pending by the mask and delivered by the unblock just
    before spinning) let that thread trigger a guard condition that ``executor.shutdown()`` had
    just destroyed, and the process died with SIGSEGV (about 1 signalled start in 100). A Python
    handler runs on the main thread between bytecodes, so nothing touches the ROS objects
    concurrently with the teardown.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, object] = {}

    def __call__(self, signum, frame) -> None:
        self.signum = signum  # no exception: a callback running now finishes, then the loop ends

    def __bool__(self) -> bool:
        return self.signum is not None

    def install(self) -> None:
        for signum in _STOP_SIGNALS:
            self._old[signum] = signal.signal(signum, self)

    def restore(self) -> None:
        for signum, handler in self._old.items():
            signal.signal(signum, handler)
        self._old.clear()


def _run(args: list[str]) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from rope_sim.adapters.ros.rope_node import RopeNode
    from rope_sim.adapters.ros.sim_core import SimCore, resolve_level
    from rope_sim.adapters.ros.world_node import WorldNode
    from rope_sim.core.params import ParamError

    nodes = []
    core = None
    executor = None
    stop = _StopRequest()
    try:
        stop.install()  # still blocked: a signal from now on waits, then only sets the flag
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        try:
            nodes.append(WorldNode())
            nodes.append(RopeNode())
            values = {**nodes[0].initial, **nodes[1].initial}
            level = resolve_level(values["level"])
        except (ParamError, ValueError) as exc:
            _log_error(str(exc))
            return 2
        world_node, rope_node = nodes
        core = SimCore(level, values, log=world_node.get_logger())
        world_node.attach(core)
        rope_node.attach(core)
        target = core.start_recording()
        world_node.get_logger().info(
            f"level {level.path} ({level.width:g} x {level.height:g} m), physics "
            f"{core.world.params['physics.rate']} Hz x real-time factor {core.ros['sim.real_time_factor']:g}"
            + (f", recording to {target}" if target else ""))
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # a pending signal lands here
        _spin(executor, world_node.get_logger(), stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # Someone else shut the context down (rclpy.shutdown): a callback running just then fails
        # on its next publish (RCLError: context is invalid). That is the shutdown, not an error.
        if rclpy.ok():
            raise
    finally:
        signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)  # a second Ctrl-C waits too
        stop.restore()
        if core is not None:
            core.close()  # finishes the recording
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _spin(executor, logger, stop=None) -> None:
    """Spin until shutdown or ``stop`` (a signal) is set; a malformed request that makes rclpy
    raise inside a service (for example a SetParameters value of an unknown type) is logged and
    dropped, never fatal. A signal is seen within one spin_once timeout (0.1 s) of its arrival."""
    import rclpy

    while rclpy.ok() and not stop:
        try:
            executor.spin_once(timeout_sec=0.1)
        except (ValueError, TypeError) as exc:
            if not rclpy.ok():
                return
            logger.error(f"dropped a malformed request: {exc}", throttle_duration_sec=2.0)


if __name__ == "__main__":
    sys.exit(main())

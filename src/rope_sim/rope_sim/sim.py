"""The ``sim`` executable: the physics node ``/world`` and the rope node ``/rope`` in one process.

    sim                                                   # or: python -m rope_sim.sim
    sim --ros-args --params-file config/rope_sim.yaml -p gravity:=5.0 -p rope.type:=rigid

The two nodes are composed in one process and share one World (the rope's bodies live in the
avatar's pymunk space); one SingleThreadedExecutor runs every callback, so the timer, the
subscriptions, the services and parameter changes never run concurrently. SIGINT / SIGTERM shut
down cleanly (exit status 0). An invalid parameter value or a level that does not load at start
is reported on stderr and exits with status 2. See docs/readme/ros.md.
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


def _run(args: list[str]) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from rope_sim.adapters.ros.rope_node import RopeNode
    from rope_sim.adapters.ros.sim_core import SimCore, resolve_level
    from rope_sim.adapters.ros.world_node import WorldNode
    from rope_sim.core.params import ParamError

    nodes = []
    core = None
    executor = None
    try:
        rclpy.init(args=args)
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
        _spin(executor, world_node.get_logger())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A signal shuts the context down at once; a callback running just then fails on its
        # next publish (RCLError: context is invalid). That is the shutdown, not an error.
        if rclpy.ok():
            raise
    finally:
        signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)  # a second Ctrl-C waits too
        if core is not None:
            core.close()  # finishes the recording
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _spin(executor, logger) -> None:
    """Spin until shutdown; a malformed request that makes rclpy raise inside a service (for
    example a SetParameters value of an unknown type) is logged and dropped, never fatal."""
    import rclpy

    while rclpy.ok():
        try:
            executor.spin_once(timeout_sec=0.1)
        except (ValueError, TypeError) as exc:
            if not rclpy.ok():
                return
            logger.error(f"dropped a malformed request: {exc}", throttle_duration_sec=2.0)


if __name__ == "__main__":
    sys.exit(main())

"""The ``sim`` executable: the physics node ``/world`` and the rope node ``/rope`` in one process.

    sim                                                   # or: python -m rope_sim.sim
    sim --ros-args --params-file config/rope_sim.yaml -p gravity:=5.0 -p rope.type:=rigid

The two nodes are composed in one process and share one World (the rope's bodies live in the
avatar's pymunk space); one executor (:mod:`rope_sim.adapters.ros.spin`) runs every callback, so
the timer, the subscriptions, the services and parameter changes never run concurrently.
SIGINT / SIGTERM shut down cleanly (exit status 0). An invalid parameter value or a level that
does not load at start is reported on stderr and exits with status 2. See docs/readme/ros.md.
"""
from __future__ import annotations

import signal
import sys

if __name__ == "__main__":
    # As early as `python -m` can: a SIGINT/SIGTERM during the imports and the start-up waits
    # until the sim spins (then it ends it cleanly) instead of leaving a KeyboardInterrupt traceback.
    signal.pthread_sigmask(signal.SIG_BLOCK, (signal.SIGINT, signal.SIGTERM))

USAGE = __doc__.split("\n\n")[1] + "\n"


def _log_error(text: str) -> None:
    sys.stderr.write(f"[sim] error: {text}\n")
    sys.stderr.flush()


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv if argv is None else argv)
    ros_start = args.index("--ros-args") if "--ros-args" in args else len(args)
    if any(a in ("-h", "--help") for a in args[1:ros_start]):
        sys.stdout.write("usage:\n" + USAGE)
        return 0
    from rope_sim.adapters.ros.spin import RosProcess

    ros = RosProcess(args)  # holds SIGINT/SIGTERM (entry points that skipped the module's hold)
    from rope_sim.adapters.ros_env import ensure_loopback_env

    ensure_loopback_env()  # before rclpy.init: DDS discovery stays on this host by default
    return _run(ros)


def _run(ros) -> int:
    core = None
    try:
        with ros:
            from rope_sim.adapters.ros.rope_node import RopeNode
            from rope_sim.adapters.ros.sim_core import SimCore, resolve_level
            from rope_sim.adapters.ros.world_node import WorldNode
            from rope_sim.core.params import ParamError

            try:
                world_node = WorldNode()
                ros.own(world_node)
                rope_node = RopeNode()
                ros.own(rope_node)
                values = {**world_node.initial, **rope_node.initial}
                level = resolve_level(values["level"])
            except (ParamError, ValueError) as exc:
                _log_error(str(exc))
                return 2
            ros.logger = world_node.get_logger()
            core = SimCore(level, values, log=world_node.get_logger())
            world_node.attach(core)
            rope_node.attach(core)
            target = core.start_recording()
            world_node.get_logger().info(
                f"level {level.path} ({level.width:g} x {level.height:g} m), physics "
                f"{core.world.params['physics.rate']} Hz x real-time factor "
                f"{core.ros['sim.real_time_factor']:g}" + (f", recording to {target}" if target else ""))
            ros.spin([world_node, rope_node])
    finally:
        if core is not None:
            core.close()  # finishes the recording
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The ``sim`` executable: the physics node ``/world`` and the rope node ``/rope`` in one process.

    sim                                                   # or: python -m rope_sim.sim
    sim --ros-args --params-file config/rope_sim.yaml -p gravity:=5.0 -p rope.type:=rigid

The two nodes are composed in one process and share one World (the rope's bodies live in the
avatar's pymunk space); one executor (:mod:`rope_sim.adapters.ros.spin`) runs every callback, so
the timer, the subscriptions, the services and parameter changes never run concurrently.
SIGINT / SIGTERM shut down cleanly (exit status 0). An invalid parameter value or a level that
does not load at start is reported on stderr and exits with status 2. See docs/ros.md.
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
    session = None
    try:
        with ros:
            from rope_sim.adapters.ros.rope_node import RopeNode
            from rope_sim.adapters.ros.session import SimSession
            from rope_sim.adapters.ros.sim_core import resolve_level
            from rope_sim.adapters.ros.world_node import WorldNode
            from rope_sim.core.params import ParamError

            try:
                world_node = ros.own(WorldNode())
                rope_node = ros.own(RopeNode())
                values = {**world_node.initial, **rope_node.initial}
                level = resolve_level(values["level"])
            except (ParamError, ValueError) as exc:
                _log_error(str(exc))
                return 2
            log = ros.logger = world_node.get_logger()
            _start_warm_up(_warm_up_order(values["rope.type"]), log)  # before any fire can arrive
            session = SimSession(level, values, log=log)
            world_node.attach(session)
            rope_node.attach(session)
            target = session.start_recording()
            pace = ("unpaced" if session.unpaced()
                    else f"real-time factor {session.ros['sim.real_time_factor']:g}")
            log.info(f"level {level.path} ({level.width:g} x {level.height:g} m), physics "
                     f"{session.world.params['physics.rate']} Hz, {pace}"
                     + (f", recording to {target}" if target else ""))
            ros.spin([world_node, rope_node])
    finally:
        if session is not None:
            session.close()  # finishes the recording
    return 0


# --- kernel warm-up -------------------------------------------------------------------------------

ROPE_KINDS = ("spring", "rigid", "straight")


def _warm_up_order(first: str) -> list[str]:
    """Every rope kind, the one the next fire will use first (any can be chosen live)."""
    return [first] + [k for k in ROPE_KINDS if k != first]


def _warm_up_kernels(kinds, log) -> None:
    """Compile (or load from the cache) the compiled rope kernels of ``kinds``, then the explicit
    spring law's, off the step's path, so the first fire of each does not stall the live sim."""
    from rope_sim.core.ropes import warm_up

    for kind in [*kinds, "explicit springs"]:
        try:
            took = warm_up(explicit=True) if kind == "explicit springs" else warm_up(kind)
        except Exception as exc:  # noqa: BLE001 -- one kind failing must not stop the others
            log.warning(f"kernel warm-up of {kind} failed: {type(exc).__name__}: {exc}")
            continue
        log.debug(f"kernels of the {kind} rope ready in {float(took):.2f} s")


def _start_warm_up(kinds, log):
    """Run :func:`_warm_up_kernels` in a daemon thread (an exit never waits for a compile)."""
    import threading

    thread = threading.Thread(target=_warm_up_kernels, args=(list(kinds), log), name="kernel_warm_up",
                              daemon=True)
    thread.start()
    return thread


if __name__ == "__main__":
    sys.exit(main())

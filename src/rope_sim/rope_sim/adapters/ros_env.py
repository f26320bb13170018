"""The DDS environment of every rope_sim process that calls ``rclpy.init`` (no rclpy in here).

Call :func:`ensure_loopback_env` (entry points) or :func:`configure_dds` first thing in
``main()``, before ``rclpy.init``: the middleware reads these variables when the first context
is created, and Fast DDS loads its profile file once per process.

Two modes, chosen by ``ROPE_SIM_DDS``:

- ``loopback`` (the default): ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (a project rule for
  every process that calls ``rclpy.init``) and the packaged Fast DDS profile (``adapters/ros/
  fastdds_loopback.xml``): shared memory for data between processes of this machine, UDP
  whitelisted to 127.0.0.1, discovery by unicast to 127.0.0.1. Every socket the process reads is
  then on 127.0.0.1. Under ``LOCALHOST`` rmw_fastrtps appends a UDPv4 transport of its own
  without an interface whitelist, which no profile reaches; it opens two send sockets (one on the
  wildcard address, one on the machine's external address) that no thread ever reads (see
  docs/ros.md and tests/ros/test_dds_loopback.py). Settings that would widen DDS (another
  profile, built-in transports, static peers, another range) are replaced, each with a note for
  the caller to print.
- ``network``: DDS as the ROS environment has it (``ROS_AUTOMATIC_DISCOVERY_RANGE``,
  ``ROS_STATIC_PEERS``, your own profile), e.g. for RViz on another machine.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import MutableMapping, Optional

__all__ = ["MODE_VAR", "LOOPBACK", "NETWORK", "PROFILE_PATH", "DdsSetup", "configure_dds",
           "ensure_loopback_env"]

MODE_VAR = "ROPE_SIM_DDS"
LOOPBACK, NETWORK = "loopback", "network"
RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
# Fast DDS 2.x reads the first name, 3.x the second; both point at the same file.
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
PROFILE_PATH = Path(__file__).resolve().parent / "ros" / "fastdds_loopback.xml"

# Dropped in loopback mode: each would add sockets or peers beyond 127.0.0.1.
_WIDENING = {
    "FASTDDS_BUILTIN_TRANSPORTS": "replaces the profile's transports",
    "ROS_STATIC_PEERS": "adds peers on other machines",
    "ROS_LOCALHOST_ONLY": "is deprecated: the LOCALHOST range set here does its job",
}


@dataclass
class DdsSetup:
    """What :func:`configure_dds` chose: the mode and notes on settings it overrode."""

    mode: str
    notes: list[str] = field(default_factory=list)


def configure_dds(environ: Optional[MutableMapping[str, str]] = None) -> DdsSetup:
    """Set up ``environ`` (default ``os.environ``) for the mode ``ROPE_SIM_DDS`` selects.

    Idempotent: a child process started with the result configures itself the same way.
    Raises ValueError, naming the variable, for an unknown mode (nothing is changed then).
    """
    env = os.environ if environ is None else environ
    mode = env.get(MODE_VAR, "").strip().lower() or LOOPBACK
    if mode not in (LOOPBACK, NETWORK):
        raise ValueError(f"{MODE_VAR}={env[MODE_VAR]!r}: expected {LOOPBACK!r} (the default: DDS "
                         f"on 127.0.0.1 only) or {NETWORK!r} (DDS as the ROS environment sets it)")
    if mode == NETWORK:
        for var in PROFILE_VARS:  # inherited from a rope_sim parent in loopback mode
            if env.get(var) == str(PROFILE_PATH):
                del env[var]
        return DdsSetup(NETWORK)
    return DdsSetup(LOOPBACK, _loopback(env))


def _loopback(env: MutableMapping[str, str]) -> list[str]:
    notes = []
    hint = f"set {MODE_VAR}={NETWORK} to use DDS beyond this machine"
    for var in PROFILE_VARS:
        theirs = env.get(var, "")
        if theirs and theirs != str(PROFILE_PATH):
            notes.append(f"{var}={theirs} is not used: rope_sim keeps DDS on 127.0.0.1 ({hint})")
        env[var] = str(PROFILE_PATH)
    for var, why in _WIDENING.items():
        if env.pop(var, None):
            notes.append(f"{var} is not used: it {why} ({hint})")
    wanted = env.get(RANGE_VAR, "").strip().upper()
    if wanted not in ("", "LOCALHOST"):
        notes.append(f"{RANGE_VAR}={env[RANGE_VAR]} is not used: rope_sim runs DDS with LOCALHOST "
                     f"({hint})")
    env[RANGE_VAR] = "LOCALHOST"
    return notes


def ensure_loopback_env(program: Optional[str] = None) -> DdsSetup:
    """:func:`configure_dds` for an entry point's ``main()``: notes go to stderr, and an unknown
    ``ROPE_SIM_DDS`` ends the program with status 2 (SystemExit) before anything started.
    ``program`` prefixes the messages (default: the running script's name, e.g. ``sim``)."""
    import sys

    if program is None:
        program = Path(sys.argv[0]).stem if sys.argv and sys.argv[0] else "rope_sim"
    try:
        setup = configure_dds()
    except ValueError as exc:
        sys.stderr.write(f"[{program}] error: {exc}\n")
        raise SystemExit(2) from None
    for note in setup.notes:
        sys.stderr.write(f"[{program}] note: {note}\n")
    return setup

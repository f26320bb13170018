"""Environment helpers shared by every entry point that calls ``rclpy.init``.

Import this module without side effects; call :func:`ensure_loopback_env`
first thing in ``main()``, before ``rclpy.init``, so that DDS discovery stays
on the loopback interface unless the user chose otherwise.
"""
from __future__ import annotations

import os
from typing import MutableMapping, Optional

__all__ = ["DISCOVERY_RANGE_VAR", "LOOPBACK_RANGE", "ensure_loopback_env"]

DISCOVERY_RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
LOOPBACK_RANGE = "LOCALHOST"


def ensure_loopback_env(environ: Optional[MutableMapping[str, str]] = None) -> str:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless it is already set.

    An unset or empty variable counts as unset. A value the user set (for
    example ``SUBNET``) is kept. Returns the value now in effect.

    ``environ`` defaults to ``os.environ``; pass another mapping in tests.
    Must run before ``rclpy.init``: the middleware reads the variable when the
    context is created.
    """
    env = os.environ if environ is None else environ
    value = env.get(DISCOVERY_RANGE_VAR, "").strip()
    if not value:
        env[DISCOVERY_RANGE_VAR] = LOOPBACK_RANGE
        value = LOOPBACK_RANGE
    return value

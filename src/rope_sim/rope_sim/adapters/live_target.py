"""``record.live``, checked in one place: where a recording streams to a Rerun viewer.

Pure standard library (no rerun import), so the sim can reject a bad value at start with the
reason before it loads Rerun, and :func:`rope_sim.adapters.rerun_log.parse_live_spec` builds the
sink from the same answer. Accepted:

- ``serve`` or ``serve:PORT`` (1..65535): a gRPC server bound to 127.0.0.1 that viewers connect to;
- ``rerun+http://HOST:PORT/proxy`` (also ``rerun+https://``, ``rerun://``) with HOST on this machine
  (127.0.0.1, localhost, ::1): a viewer already listening there.
"""
from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import urlparse

__all__ = ["DEFAULT_SERVE_PORT", "LOOPBACK_HOSTS", "LiveTarget", "parse_live_target", "live_problem"]

DEFAULT_SERVE_PORT = 9876  # Rerun's own default gRPC port
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
SCHEMES = ("rerun+http", "rerun+https", "rerun")
_EXPECTED = "expected 'serve', 'serve:PORT' or rerun+http://127.0.0.1:PORT/proxy"


@dataclass(frozen=True)
class LiveTarget:
    """Either ``serve_port`` (serve on 127.0.0.1) or ``url`` (connect to a viewer) is set."""

    serve_port: int | None = None
    url: str | None = None


def parse_live_target(spec: str) -> LiveTarget:
    """The target ``spec`` names; ValueError with the reason (naming record.live) otherwise."""
    text = (spec or "").strip()
    if text == "serve":
        return LiveTarget(serve_port=DEFAULT_SERVE_PORT)
    if text.startswith("serve:"):
        port = text.split(":", 1)[1]
        if not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"record.live {spec!r}: serve:PORT needs a port from 1 to 65535")
        return LiveTarget(serve_port=int(port))
    url = urlparse(text)
    if url.scheme not in SCHEMES:
        raise ValueError(f"record.live {spec!r}: {_EXPECTED}")
    if (url.hostname or "") not in LOOPBACK_HOSTS:
        raise ValueError(f"record.live {spec!r}: only a viewer on this machine (127.0.0.1) is allowed")
    try:
        url.port  # (urlparse checks the port's range only when it is read)
    except ValueError:
        raise ValueError(f"record.live {spec!r}: the port must be from 1 to 65535") from None
    if url.path != "/proxy":
        raise ValueError(f"record.live {spec!r}: the URL must end in /proxy ({_EXPECTED})")
    return LiveTarget(url=text)


def live_problem(spec: str) -> str | None:
    """Why ``spec`` is not a usable ``record.live``, or None."""
    try:
        parse_live_target(spec)
    except ValueError as exc:
        return str(exc)
    return None

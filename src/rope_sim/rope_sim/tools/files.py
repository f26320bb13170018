"""Small file helpers shared by the command-line tools."""
from __future__ import annotations

import json
import os
from typing import Any


def write_json_atomic(path: str, data: Any) -> None:
    """Write JSON to ``path`` through a temporary file, so a failed run leaves no half file.

    Raises OSError (the caller reports it).
    """
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, path)

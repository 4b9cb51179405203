"""Reading back the JSON records strandcap writes (summary, config, metrics, demo record)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from strandcap.core.errors import FormatError


def read_json_object(path: str | os.PathLike) -> dict:
    """The JSON object in ``path``; a missing, unreadable or non-object file is a FormatError
    naming it."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(path, f"not readable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise FormatError(path, "expected a JSON object")
    return data

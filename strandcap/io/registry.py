"""One registry of file formats, keyed by kind (strands, gaussians, mesh) and extension.

Readers take a path (+ keyword options) and return a container; writers take the container and
a path. Every reader error reaches the user as one :class:`FormatError` sentence naming the file;
every write is atomic.
"""

from __future__ import annotations

import os
import struct
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from strandcap.core.errors import FormatError, StrandcapError


@dataclass(frozen=True)
class Format:
    """A registered file format.

    Attributes:
        name: short name shown in ``strandcap formats``.
        kind: ``"strands"``, ``"gaussians"`` or ``"mesh"``.
        extensions: lower-case extensions with the dot (``(".usdc", ".usd")``).
        reader: ``reader(path, **options) -> container`` or None.
        writer: ``writer(container, path, **options) -> None`` or None.
        description: one line for help texts.
    """

    name: str
    kind: str
    extensions: tuple[str, ...]
    reader: Callable | None
    writer: Callable | None
    description: str = ""


_FORMATS: dict[tuple[str, str], Format] = {}


def register(fmt: Format) -> Format:
    for ext in fmt.extensions:
        _FORMATS[(fmt.kind, ext.lower())] = fmt
    return fmt


def formats(kind: str | None = None) -> list[Format]:
    """Registered formats (each once), optionally of one kind."""
    seen, out = set(), []
    for (k, _), fmt in sorted(_FORMATS.items()):
        if (kind is None or k == kind) and id(fmt) not in seen:
            seen.add(id(fmt))
            out.append(fmt)
    return out


def format_for(path: str | os.PathLike, kind: str, mode: str) -> Format:
    ext = Path(path).suffix.lower()
    fmt = _FORMATS.get((kind, ext))
    if fmt is None or (mode == "read" and fmt.reader is None) or (mode == "write" and fmt.writer is None):
        can = sorted(
            e
            for (k, e), f in _FORMATS.items()
            if k == kind and (f.reader if mode == "read" else f.writer) is not None
        )
        raise FormatError(
            path, f"cannot {mode} {kind} as '{ext or '(no extension)'}'; known: {', '.join(can)}"
        )
    return fmt


def require_file(path) -> Path:
    """``path`` as a Path, or one FormatError sentence where it is missing or a folder."""
    p = Path(path)
    if not p.exists():
        raise FormatError(path, "file not found")
    if p.is_dir():
        raise FormatError(path, "is a folder, not a file")
    return p


def guarded_read(path, reader: Callable, **options):
    """Run ``reader(path)`` and turn any low-level failure into one FormatError sentence."""
    p = require_file(path)
    try:
        return reader(p, **options)
    except StrandcapError:
        raise
    except (EOFError, struct.error, zipfile.BadZipFile) as exc:
        raise FormatError(path, f"truncated or corrupt file ({exc})") from None
    except (ValueError, KeyError, IndexError, TypeError, UnicodeDecodeError) as exc:
        raise FormatError(path, _sentence(exc)) from None
    except OSError as exc:
        raise FormatError(path, f"cannot read ({exc.strerror or exc})") from None
    except Exception as exc:  # noqa: BLE001 - third-party parsers raise their own types
        raise FormatError(path, f"unreadable ({type(exc).__name__}: {_sentence(exc)})") from None


def _sentence(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text.rstrip(".")


def read(kind: str, path, **options):
    fmt = format_for(path, kind, "read")
    return guarded_read(path, fmt.reader, **options)


def write(kind: str, obj, path, **options) -> None:
    fmt = format_for(path, kind, "write")
    fmt.writer(obj, Path(path), **options)


def read_strands(path, **options):
    """Read a strand file of any registered format (by extension). Points end up in mm."""
    return read("strands", path, **options)


def write_strands(strands, path, **options) -> None:
    """Write strands to any registered format (by extension), atomically."""
    write("strands", strands, path, **options)


def read_gaussians(path, **options):
    return read("gaussians", path, **options)


def write_gaussians(gaussians, path, **options) -> None:
    write("gaussians", gaussians, path, **options)


def read_mesh(path, **options):
    return read("mesh", path, **options)


def write_mesh(mesh, path, **options) -> None:
    write("mesh", mesh, path, **options)

"""Outputs that are complete or absent: atomic file and folder writes, and up-front checks of output paths.

Every file the testbed writes goes through a temporary sibling (``.NAME.partial-XXXX``) that is renamed
over the target only when it is complete (:func:`atomic_path`, :func:`write_text`), so an existing output
is never touched until its replacement is whole, and an interrupted run leaves the old file (or nothing).
A folder of results (:func:`atomic_folder`) is written into a temporary sibling folder first; then

* a new target folder is that folder, renamed (one atomic step);
* an existing target gets an ``INCOMPLETE`` marker, the new files are moved in one by one (each move
  atomic), the files of the previous run that this run did not write again are removed, and the marker
  is removed last. Files in the target that no run of the job wrote are left alone, so ``-o .`` is safe.

A leftover ``.NAME.partial-XXXX`` (a killed process) or ``INCOMPLETE`` marker says what it is.

:func:`check_output_file` and :func:`check_output_folder` find the usual mistakes (a folder where a file
is expected, a file in the way of a folder, an unwritable parent) *before* any work starts, naming the
option. This module imports nothing from the package, so every layer may use it.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

__all__ = [
    "atomic_path",
    "write_text",
    "write_json",
    "jsonable",
    "atomic_folder",
    "check_output_file",
    "check_output_folder",
    "MANIFEST",
    "INCOMPLETE",
]

#: Name of the file, inside a folder written by :func:`atomic_folder`, listing the files of that run.
MANIFEST = ".dobc-mj-files.json"
#: Marker present in a folder only while :func:`atomic_folder` moves a new run into it.
INCOMPLETE = "INCOMPLETE"


def _partial_name(path: Path) -> str:
    return f".{path.name}.partial-"


def _existing_ancestor(path: Path) -> Path:
    p = path.absolute().parent
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_parent(path: Path, what: str) -> None:
    anc = _existing_ancestor(path)
    if not anc.is_dir():
        raise ValueError(f"{what} {str(path)!r}: {str(anc)!r} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {str(path)!r}: the folder {str(anc)!r} is not writable")


def check_output_file(path, what: str = "output file", *, suffix: str | None = None) -> Path:
    """Check that ``path`` can be written as a file; return it as a Path.

    Raises ``ValueError`` naming ``what`` (e.g. ``"--json"``) when ``path`` is a folder, a parent is a
    file, the nearest existing parent folder or the file itself is not writable, or ``suffix`` is given
    and the name does not end in it. Nothing is created.
    """
    if path is None or str(path).strip() == "":
        raise ValueError(f"{what}: empty path")
    p = Path(path)
    if suffix is not None and p.suffix != suffix:
        raise ValueError(f"{what} {str(p)!r} must end in {suffix}")
    if p.is_dir():
        raise ValueError(f"{what} {str(p)!r} is a folder; expected a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{what} {str(p)!r} exists and is not writable")
    _check_parent(p, what)
    return p


def check_output_folder(path, what: str = "output folder") -> Path:
    """Check that ``path`` can be used as an output folder (it may not exist yet); return it as a Path.

    Raises ``ValueError`` naming ``what`` when ``path`` is a file, a parent is a file, or the folder (or its
    nearest existing parent) is not writable. Nothing is created.
    """
    if path is None or str(path).strip() == "":
        raise ValueError(f"{what}: empty path")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{what} {str(p)!r} is a file; expected a folder")
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise ValueError(f"{what} {str(p)!r} is not writable")
        return p
    _check_parent(p, what)
    return p


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _mode_for(path: Path) -> int:
    """Permission bits for a new ``path``: those of the file it replaces, else 0o666 minus the umask, as
    ``open`` would give (``mkstemp`` creates its files private)."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        return 0o666 & ~_umask()


def _make_parents(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; return those created, deepest first."""
    created = []
    p = folder.absolute()
    while not p.exists():
        created.append(p)
        p = p.parent
    folder.mkdir(parents=True, exist_ok=True)
    return created


def _remove_empty(created: list[Path]) -> None:
    for p in created:
        with contextlib.suppress(OSError):
            p.rmdir()


@contextlib.contextmanager
def atomic_path(path, *, suffix: str | None = None):
    """Context manager yielding a temporary path in ``path``'s folder; renamed to ``path`` on success.

    The temporary file keeps ``path``'s extension (for writers that look at it, e.g. ``savefig``). On an
    exception (KeyboardInterrupt included) it is removed, ``path`` is left as it was, and folders created
    for it are removed again.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder; expected a file name")
    created = _make_parents(path.parent)
    fd, tmp = tempfile.mkstemp(prefix=_partial_name(path), suffix=path.suffix if suffix is None else suffix,
                               dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, _mode_for(path))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        _remove_empty(created)
        raise


def write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`); returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return Path(path)


def jsonable(value):
    """``value`` with numpy arrays and scalars as lists and numbers, paths as strings, and NaN / ±inf as None
    (JSON has neither; the surrounding fields say why a number is missing)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):  # numpy arrays and scalars
        return jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def write_json(path, payload, *, default=None) -> Path:
    """Write ``payload`` as indented JSON atomically, through :func:`jsonable` (never a NaN in the file)."""
    return write_text(path, json.dumps(jsonable(payload), indent=2, default=default, allow_nan=False) + "\n")


def _previous_files(target: Path) -> list[str]:
    try:
        names = json.loads((target / MANIFEST).read_text())
    except (OSError, ValueError):
        return []
    return [n for n in names if isinstance(n, str) and "/" not in n and n not in ("", ".", "..")]


def _commit(tmp: Path, target: Path) -> None:
    names = sorted(p.name for p in tmp.iterdir() if p.name != MANIFEST)
    (tmp / MANIFEST).write_text(json.dumps(names) + "\n")
    if not target.exists():
        os.chmod(tmp, 0o777 & ~_umask())  # as mkdir would (mkdtemp makes it private)
        os.rename(tmp, target)
        return
    if not target.is_dir():
        raise NotADirectoryError(f"{target} is a file; expected a folder")
    marker = target / INCOMPLETE
    marker.write_text(f"A new run is being moved into this folder from {tmp.name}; if this file stays, the "
                      "move was interrupted and the folder mixes two runs.\n")
    stale = [n for n in _previous_files(target) if n not in names]
    for name in names:
        dst = target / name
        if dst.is_dir() and not (tmp / name).is_dir():
            raise IsADirectoryError(f"{dst} is a folder; the new run has a file of that name")
        if dst.is_dir():
            shutil.rmtree(dst)
        os.replace(tmp / name, dst)
    for name in stale:
        p = target / name
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                p.unlink()
    os.replace(tmp / MANIFEST, target / MANIFEST)
    marker.unlink()
    shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def atomic_folder(path):
    """Context manager yielding a temporary folder whose files become the folder ``path`` on success.

    See the module docstring for the commit. On an exception (KeyboardInterrupt included) the temporary
    folder is removed, ``path`` is left as it was, and parent folders created for it are removed again:
    no empty output folder is left behind.
    """
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(f"{target} is a file; expected a folder")
    parent = target.absolute().parent
    created = _make_parents(parent)
    # Beside the target; inside it when only the (existing) target is writable: a rename needs one filesystem.
    base = target if target.is_dir() and not os.access(parent, os.W_OK | os.X_OK) else parent
    tmp = Path(tempfile.mkdtemp(prefix=_partial_name(target), dir=base))
    try:
        yield tmp
        _commit(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(created)
        raise

"""Atomic outputs: a file or a folder appears complete or not at all.

Every writer of the package goes through these helpers, so that an
interrupted or failed command never leaves a half-written output, and an
existing output is replaced only when the caller asks for it:

* :func:`atomic_file` writes a file under a temporary name beside its
  destination and renames it into place when the block succeeds;
* :func:`write_text`, :func:`write_bytes` and :func:`write_json` are its
  one-call forms (JSON deterministic: keys sorted, 2-space indent);
* :func:`staging_folder` builds a folder under a temporary name beside its
  destination and publishes it when the block succeeds (:func:`publish_folder`:
  the whole folder replaced, or its entries merged into an existing one).

Temporary names start with a dot and the destination's name, so a
leftover of a killed process is recognisable (``.NAME.tmp-*``).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from typing import IO, Any

from gst_filters.errors import BadFileError

__all__ = [
    "atomic_file",
    "atomic_path",
    "check_new_file",
    "dump_json",
    "fix_modes",
    "publish_folder",
    "staging_folder",
    "write_bytes",
    "write_json",
    "write_text",
]


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def check_new_file(path, *, overwrite: bool) -> str:
    """``path`` as a string, or :class:`BadFileError` where it exists and
    ``overwrite`` is False, or its folder does not exist."""
    path = os.fspath(path)
    if os.path.lexists(path) and not overwrite:
        raise BadFileError(f"{path}: exists; refusing to overwrite")
    if os.path.isdir(path):
        raise BadFileError(f"{path}: is a folder")
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise BadFileError(f"{path}: folder {d} does not exist")
    return path


def atomic_path(path) -> str:
    """A new empty temporary file beside ``path`` (same folder, same
    extension, the permissions of an ordinary new file), for writers that
    need a file name (pymeshlab, plyfile).  The caller renames or removes it;
    :func:`atomic_file` does both."""
    path = os.fspath(path)
    d, base = os.path.split(os.path.abspath(path))
    ext = os.path.splitext(base)[1]
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=".tmp" + ext, dir=d)
    except OSError as exc:
        raise BadFileError(f"{path}: cannot write beside it ({exc.strerror or exc})") from None
    os.close(fd)
    # mkstemp makes the file private (0600); the renamed output keeps the
    # permissions an ordinary new file gets (0666 less the umask)
    os.chmod(tmp, 0o666 & ~_umask())
    return tmp


@contextmanager
def atomic_file(path, *, overwrite: bool = False) -> Iterator[str]:
    """Yield a temporary file name beside ``path``; rename it to ``path``
    when the block succeeds, remove it when it fails.

    Raises
    ------
    BadFileError
        ``path`` exists and ``overwrite`` is False, or its folder does not exist.
    """
    path = check_new_file(path, overwrite=overwrite)
    tmp = atomic_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _write(path, data: bytes | str, overwrite: bool) -> None:
    with atomic_file(path, overwrite=overwrite) as tmp:
        fh: IO[Any]
        if isinstance(data, bytes):
            with open(tmp, "wb") as fh:
                fh.write(data)
        else:
            with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(data)


def write_text(path, text: str, *, overwrite: bool = False) -> None:
    """UTF-8 text to ``path``, atomically."""
    _write(path, text, overwrite)


def write_bytes(path, data: bytes, *, overwrite: bool = False) -> None:
    """Bytes to ``path``, atomically."""
    _write(path, data, overwrite)


def dump_json(obj: Any) -> str:
    """Deterministic JSON text: keys sorted, 2-space indent, no NaN, a final newline."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_json(path, obj: Any, *, overwrite: bool = False) -> None:
    """:func:`dump_json` of ``obj`` to ``path``, atomically."""
    try:
        text = dump_json(obj)
    except ValueError as exc:  # NaN or inf: a value that JSON cannot hold
        raise BadFileError(f"{os.fspath(path)}: cannot write {exc}") from None
    write_text(path, text, overwrite=overwrite)


def fix_modes(folder: str) -> None:
    """Give ``folder`` and everything in it the modes a plain mkdir/open
    would (temporary names are created private)."""
    um = _umask()
    os.chmod(folder, 0o777 & ~um)
    for dirpath, dirnames, filenames in os.walk(folder):
        for d in dirnames:
            os.chmod(os.path.join(dirpath, d), 0o777 & ~um)
        for f in filenames:
            os.chmod(os.path.join(dirpath, f), 0o666 & ~um)


def publish_folder(tmp: str, out: str, *, replace: bool = False, merge: bool = False) -> None:
    """Move the finished folder ``tmp`` to ``out``.

    ``out`` absent: ``tmp`` is renamed to it.  ``out`` present: with
    ``merge``, each entry of ``tmp`` replaces the entry of that name in
    ``out`` (other entries are kept); with ``replace``, the whole folder is
    swapped (the old one removed after the rename); with neither,
    :class:`BadFileError`.
    """
    out = os.path.abspath(out)
    fix_modes(tmp)
    if not os.path.lexists(out):
        os.rename(tmp, out)
        return
    if not os.path.isdir(out) or os.path.islink(out):
        raise BadFileError(f"{out}: exists and is not a folder")
    if merge:
        for name in sorted(os.listdir(tmp)):
            dst = os.path.join(out, name)
            if os.path.isdir(dst) and not os.path.islink(dst):
                shutil.rmtree(dst)
            elif os.path.lexists(dst):
                os.unlink(dst)
            os.replace(os.path.join(tmp, name), dst)
        os.rmdir(tmp)
        return
    if not replace:
        raise BadFileError(f"{out}: exists; refusing to overwrite")
    trash = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.old-", dir=os.path.dirname(out))
    try:
        os.rename(out, os.path.join(trash, "old"))
        os.rename(tmp, out)
    finally:
        shutil.rmtree(trash, ignore_errors=True)


@contextmanager
def staging_folder(out, *, replace: bool = False, merge: bool = False) -> Iterator[str]:
    """Yield a new empty folder beside ``out``; publish it as ``out``
    (:func:`publish_folder`) when the block succeeds, remove it when it
    fails.

    Raises
    ------
    BadFileError
        the folder that is to hold ``out`` does not exist or is not writable.
    """
    out = os.path.abspath(os.fspath(out))
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise BadFileError(f"{out}: folder {parent} does not exist")
    try:
        tmp = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.tmp-", dir=parent)
    except OSError as exc:
        raise BadFileError(f"{out}: cannot create a folder beside it ({exc.strerror or exc})") from None
    try:
        yield tmp
        publish_folder(tmp, out, replace=replace, merge=merge)
    finally:
        if os.path.lexists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)

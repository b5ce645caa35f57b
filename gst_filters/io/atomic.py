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
leftover of a killed process is recognisable (``.NAME.tmp-<pid>-*``,
``.NAME.old-<pid>-*``); the next :func:`staging_folder` of that
destination removes those whose process is gone
(:func:`remove_stale_temporaries`).

What an output may be
---------------------
:func:`check_output_folder` is the one check of every output folder (``gst
run -o``, ``gst batch -o``, ``gst evaluate -o``, ``gst dataset build OUT``,
the sample projects' folders): never the empty name, the filesystem root,
the home or the current folder (or a folder holding either), an input of
the command or a folder holding one; an existing folder only where it is
empty or the tool's own output of that kind, which the marker file
:data:`OUTPUT_MARKER` proves (:func:`staging_folder` writes it into every
output folder, so it is published with it).  :func:`check_output_file`
is the check of an output file: never an input of the command, never a
folder, in a folder that exists.  Both make sure an entry can be created
where the output will go (a permission, a read-only file system), so that
a command refuses before its work rather than after it.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import IO, Any

from gst_filters.errors import BadFileError

__all__ = [
    "OUTPUT_MARKER",
    "OutputExistsError",
    "atomic_file",
    "atomic_path",
    "check_new_file",
    "check_output_file",
    "check_output_folder",
    "dump_json",
    "fix_modes",
    "output_kind",
    "publish_folder",
    "remove_stale_temporaries",
    "staging_folder",
    "write_marker",
    "write_bytes",
    "write_json",
    "write_text",
]


#: the file that marks a folder as the tool's output: JSON
#: ``{"format": "gst-output", "kind": KIND}``, KIND one of ``run``,
#: ``batch``, ``evaluation``, ``dataset``, ``project``, ``pose``
OUTPUT_MARKER = ".gst-output"
_MARKER_FORMAT = "gst-output"


class OutputExistsError(BadFileError):
    """An output that exists where replacing it was not asked for (a
    command catches it to say how to go on).  ``path``: the output."""

    def __init__(self, path: str):
        super().__init__(f"{path}: exists; refusing to overwrite")
        self.path = path


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def check_new_file(path, *, overwrite: bool) -> str:
    """``path`` as a string, or :class:`BadFileError` where it exists and
    ``overwrite`` is False, or its folder does not exist."""
    path = os.fspath(path)
    if not path:
        raise BadFileError("'': an empty name is not a file name")
    if os.path.lexists(path) and not overwrite:
        raise BadFileError(f"{path}: exists; refusing to overwrite")
    if os.path.isdir(path):
        raise BadFileError(f"{path}: is a folder")
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise BadFileError(f"{path}: folder {d} does not exist")
    return path


def check_output_file(path, *, inputs: Iterable = (), overwrite: bool = False) -> str:
    """``path`` as a string where a command may write its output file: as
    :func:`check_new_file`, never one of the command's ``inputs``
    (compared as resolved paths: a link to an input is that input), and in
    a folder where a file can be created (:func:`_check_writable`), so that
    a command finds out before its work, not when it writes.

    Raises
    ------
    BadFileError
        ``path`` is an input, or no file can be created beside it; or as
        :func:`check_new_file`.
    """
    path = os.fspath(path)
    if path:
        real = os.path.realpath(path)
        for p in inputs:
            if p is not None and os.fspath(p) and os.path.realpath(os.fspath(p)) == real:
                raise BadFileError(f"{path}: is an input of this command; refusing to overwrite it")
    path = check_new_file(path, overwrite=overwrite)
    _check_writable(path, folder=False)
    return path


def _check_writable(path: str, *, folder: bool) -> None:
    """BadFileError where nothing can be created beside ``path`` (no
    permission, a read-only file system, a folder such as /proc): a
    temporary entry of the name :func:`atomic_path` or :func:`staging_folder`
    would create is made and removed at once, so the message is the one
    the write itself would give."""
    parent = os.path.dirname(os.path.abspath(path))
    prefix = f".{os.path.basename(os.path.abspath(path))}.tmp-{os.getpid()}-"
    try:
        if folder:
            os.rmdir(tempfile.mkdtemp(prefix=prefix, dir=parent))
        else:
            fd, tmp = tempfile.mkstemp(prefix=prefix, dir=parent)
            os.close(fd)
            os.unlink(tmp)
    except OSError as exc:
        what = "create a folder" if folder else "write"
        raise BadFileError(f"{path}: cannot {what} beside it ({exc.strerror or exc})") from None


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
    trash = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.old-{os.getpid()}-", dir=os.path.dirname(out))
    try:
        os.rename(out, os.path.join(trash, "old"))
        os.rename(tmp, out)
    finally:
        shutil.rmtree(trash, ignore_errors=True)


@contextmanager
def staging_folder(out, *, replace: bool = False, merge: bool = False, marker: str | None = None) -> Iterator[str]:
    """Yield a new empty folder beside ``out``; publish it as ``out``
    (:func:`publish_folder`) when the block succeeds, remove it when it
    fails.  The temporaries a killed process left beside ``out`` are
    removed first (:func:`remove_stale_temporaries`).

    ``marker``: the kind of output (:func:`write_marker`), written into the
    folder before the block, so that ``out`` appears with its marker.

    Raises
    ------
    BadFileError
        the folder that is to hold ``out`` does not exist or is not writable.
    """
    out = os.path.abspath(os.fspath(out))
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise BadFileError(f"{out}: folder {parent} does not exist")
    remove_stale_temporaries(out)
    try:
        tmp = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.tmp-{os.getpid()}-", dir=parent)
    except OSError as exc:
        raise BadFileError(f"{out}: cannot create a folder beside it ({exc.strerror or exc})") from None
    try:
        if marker is not None:
            write_marker(tmp, marker)
        yield tmp
        publish_folder(tmp, out, replace=replace, merge=merge)
    finally:
        if os.path.lexists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists (on this machine)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    except OSError:
        return False
    return True


def remove_stale_temporaries(out) -> list[str]:
    """Remove the temporary folders a killed process left beside ``out``
    (``.NAME.tmp-*`` of :func:`staging_folder`, ``.NAME.old-*`` of
    :func:`publish_folder`); return their paths.

    A temporary folder whose name carries the id of a process that is
    still running (``.NAME.tmp-<pid>-*``) is kept: it belongs to a command
    in progress.  Files and links of those names are not the tool's and are
    kept too.
    """
    out = os.path.abspath(os.fspath(out))
    parent, base = os.path.split(out)
    try:
        names = sorted(os.listdir(parent))
    except OSError:
        return []
    gone = []
    for name in names:
        head = next((h for h in (f".{base}.tmp-", f".{base}.old-") if name.startswith(h)), None)
        path = os.path.join(parent, name)
        if head is None or os.path.islink(path) or not os.path.isdir(path):
            continue
        pid, sep, _ = name[len(head) :].partition("-")
        if sep and pid.isdigit() and _alive(int(pid)):
            continue
        shutil.rmtree(path, ignore_errors=True)
        gone.append(path)
    return gone


# ---------------------------------------------------------------------------
# what an output folder may be
def write_marker(folder, kind: str) -> None:
    """Mark ``folder`` as the tool's output of ``kind`` (:data:`OUTPUT_MARKER`)."""
    write_text(os.path.join(folder, OUTPUT_MARKER), dump_json({"format": _MARKER_FORMAT, "kind": kind}), overwrite=True)


def output_kind(folder) -> str | None:
    """The kind of output ``folder``'s marker names, or None where it has no
    marker of the tool's (missing, unreadable or another format)."""
    try:
        with open(os.path.join(os.fspath(folder), OUTPUT_MARKER), encoding="utf-8") as fh:
            doc = json.loads(fh.read(4096))
    except (OSError, ValueError):
        return None
    if isinstance(doc, dict) and doc.get("format") == _MARKER_FORMAT and isinstance(doc.get("kind"), str):
        return doc["kind"]
    return None


def _within(path: str, folder: str) -> bool:
    """``path`` is ``folder`` or below it (both resolved)."""
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def _refuse_place(out: str, inputs: Iterable) -> None:
    """BadFileError where ``out`` is the root, the home or the current
    folder, an input, or a folder that holds one of them."""
    real = os.path.realpath(out)
    if real == os.path.dirname(real):
        raise BadFileError(f"{out}: is the filesystem root; refusing to write there")
    places = [("home folder", os.path.expanduser("~"))]
    try:
        places.append(("current folder", os.getcwd()))
    except OSError:  # the current folder was removed: nothing to protect
        pass
    for name, where in places:
        w = os.path.realpath(where)
        if w == real:
            raise BadFileError(f"{out}: is the {name}; refusing to write there")
        if _within(w, real):
            raise BadFileError(f"{out}: holds the {name} ({where}); refusing to write there")
    for p in inputs:
        if p is None or not os.fspath(p):
            continue
        rp = os.path.realpath(os.fspath(p))
        if rp == real:
            raise BadFileError(f"{out}: is an input of this command; refusing to write there")
        if _within(rp, real):
            raise BadFileError(f"{out}: holds the input {os.fspath(p)}; refusing to write there")


def check_output_folder(
    out,
    *,
    kind: str,
    inputs: Iterable = (),
    force: bool = False,
    into: bool = False,
    ours: Callable[[str], bool] | None = None,
) -> str:
    """``out`` as an absolute path where a command may write its output folder.

    Parameters
    ----------
    out : str or path
        the output folder.
    kind : str
        the kind of output (the marker's, :func:`write_marker`).
    inputs : iterable of str or path
        the command's input files and folders: ``out`` is none of them and
        holds none of them.
    force : bool
        an existing folder may be replaced (where it may be at all).
    into : bool
        an existing folder is written into (merged into, resumed) rather
        than replaced: allowed without ``force``.
    ours : callable (folder) -> bool, optional
        recognises a folder of ``kind`` the tool wrote without a marker (a
        dataset folder by its manifest).

    Returns
    -------
    str

    Raises
    ------
    BadFileError
        ``out`` is the empty name, the filesystem root, the home or the
        current folder or holds either, is an input or holds one; its
        parent folder does not exist or nothing can be created in it (no
        permission, a read-only file system: found before the command's
        work); it exists and is not a folder, holds files and is not the
        tool's output of ``kind`` (even with ``force``), or may not be
        replaced or written into (its own permissions).
    OutputExistsError
        ``out`` exists (and may be replaced) but neither ``force`` nor ``into``.
    """
    raw = os.fspath(out)
    if not raw:
        raise BadFileError("'': an empty name is not a folder name")
    out = os.path.abspath(raw)
    _refuse_place(out, inputs)
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise BadFileError(f"{out}: parent folder {parent} does not exist")
    if not os.path.lexists(out):
        _check_writable(out, folder=True)
        return out
    if os.path.islink(out) or not os.path.isdir(out):
        raise BadFileError(f"{out}: exists and is not a folder; refusing to replace it")
    what = "write into it" if into else "replace it"
    try:
        empty = not os.listdir(out)
    except OSError as exc:
        raise BadFileError(f"{out}: cannot read it ({exc.strerror or exc})") from None
    if not empty:
        found = output_kind(out)
        if found is None and not (ours is not None and ours(out)):
            raise BadFileError(f"{out}: holds files this tool did not write; refusing to {what}")
        if found is not None and found != kind:
            raise BadFileError(f"{out}: holds {found} output, not {kind} output; refusing to {what}")
    if not (force or into):
        raise OutputExistsError(out)
    if not os.access(out, os.W_OK | os.X_OK):
        # (a folder is replaced by renaming it away, or written into: either
        # needs its own write permission)
        raise BadFileError(f"{out}: cannot {what} ({os.strerror(errno.EACCES)})")
    _check_writable(out, folder=True)
    return out

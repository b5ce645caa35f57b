"""Where numba caches the compiled kernels (``@njit(cache=True)``).

numba writes its cache beside a kernel's source (``__pycache__``) or, where
that folder cannot be written (an installed package), in the user's cache
folder (``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``).  Where neither can
be written (a shared install run by a user whose home is read-only or
absent, a service account) every ``cache=True`` kernel fails as its module
is imported ("cannot cache function ...: no locator available"), a
traceback before any command runs.  :func:`ensure_cache_dir` then points
numba at a folder of this user's in the temporary folder
(``NUMBA_CACHE_DIR``); nothing changes where numba has a place of its own
or where ``NUMBA_CACHE_DIR`` is set.  The cache holds compiled code only:
the results do not depend on where it is.
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile

__all__ = ["ensure_cache_dir", "prefer_openmp"]


def _can_create(path: str) -> bool:
    """Whether ``path`` is a writable folder or can be made one (its
    nearest existing ancestor is writable)."""
    p = os.path.abspath(path)
    while not os.path.exists(p):
        parent = os.path.dirname(p)
        if parent == p:
            return False
        p = parent
    return os.path.isdir(p) and os.access(p, os.W_OK | os.X_OK)


def _user_cache_dir() -> str:
    """numba's own user-wide cache folder (its ``appdirs`` on Linux and macOS)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "numba")


def _private_dir() -> str:
    """A folder of this user's alone in the temporary folder: the same one
    on every run where it is this user's and private; a new one otherwise
    (it was made by someone else, who could plant compiled code in it)."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    path = os.path.join(tempfile.gettempdir(), f"gst-numba-cache-{uid}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        st = os.lstat(path)
        if stat.S_ISDIR(st.st_mode) and st.st_uid == uid and not st.st_mode & 0o077:
            return path
    except OSError:
        pass
    return tempfile.mkdtemp(prefix="gst-numba-cache-")


def ensure_cache_dir() -> None:
    """Give numba a cache folder where it has none (see the module notes)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    package = os.path.dirname(os.path.abspath(__file__))
    in_tree = os.path.join(package, "__pycache__")
    if _can_create(in_tree if os.path.isdir(in_tree) else package) or _can_create(_user_cache_dir()):
        return
    try:
        path = _private_dir()
    except OSError:
        return  # (no temporary folder either: numba says what is wrong)
    os.environ["NUMBA_CACHE_DIR"] = path
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before us: its configuration is read already
        numba.core.config.CACHE_DIR = path


def prefer_openmp() -> None:
    """OpenMP first among numba's threading layers, unless the user chose
    (``NUMBA_THREADING_LAYER``, ``NUMBA_THREADING_LAYER_PRIORITY``): numba
    otherwise tries TBB first and warns on every run where an old TBB is
    installed (Debian's 2021.5).  The parallel kernels write disjoint rows,
    so their bytes do not depend on the layer or the thread count."""
    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return
    numba = sys.modules.get("numba")
    if numba is None:
        os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = "omp workqueue tbb"
    else:  # imported before us: its configuration is read already
        numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

"""Cloth-cloth candidate pairs kept from one contact pass to the next.

A :class:`ContactCandidates` is a Verlet list: candidates built with boxes
grown by a skin hold every pair a pass can find for as long as no vertex
has moved that skin, so the passes in between test only those.
:func:`kept_lists` is the policy both cloth-cloth tests share: reuse the
kept lists, patch them for a few fast vertices, rebuild them, or hash
afresh.  Either way a pass finds the same pairs in the same order as with
a fresh hash: the same bytes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["ContactCandidates", "kept_lists"]


class ContactCandidates:
    """Cloth-cloth candidate pairs kept from one pass to the next (a Verlet
    list): built with the triangles' boxes grown by ``thickness + 2 skin``,
    they hold every pair a pass can find for as long as no vertex has moved
    ``skin`` (in any coordinate) since the build, so a pass then tests only
    these instead of hashing every triangle again.  A pass finds the same
    pairs in the same order as with a fresh hash: the same bytes.

    A few vertices that moved farther (a vertex caught between two layers
    jitters by a millimetre a pass while the rest of the cloth has settled)
    do not force a rebuild: up to ``max_patched`` of them get their
    candidates by brute force, and so do the triangles at them.

    Pass one to :func:`self_contact` for a mesh whose topology and welding
    stay the same (one per drape phase).
    """

    def __init__(self, skin: float = 0.001, max_patched: int = 8, backoff: int = 4):
        if not (np.isfinite(skin) and skin > 0):
            raise ValueError(f"skin must be > 0, got {skin!r}")
        self.skin = float(skin)
        self.max_patched = int(max_patched)
        self.backoff = int(backoff)
        self.Xref = None
        self.thickness = None
        self.ptr = None
        self.cand = None
        self.room = 0  # the longest candidate row of the last build
        self._unused = False
        self._cold = 0
        self.builds = 0
        self.uses = 0
        self.patched = 0
        self.cold = 0

    def matches(self, X, thickness: float) -> bool:
        return self.Xref is not None and self.Xref.shape == X.shape and self.thickness == thickness

    def used(self, patched: bool):
        self._unused = False
        if patched:
            self.patched += 1
        else:
            self.uses += 1

    def build_now(self) -> bool:
        """Whether a stale list is to be rebuilt now.  A list that went
        stale before its first use (the cloth moving fast: the sew) is not
        worth its build: the next ``backoff`` passes hash afresh instead."""
        if self._unused:
            self._unused = False
            self.Xref = None
            self._cold = self.backoff
        if self._cold > 0:
            self._cold -= 1
            self.cold += 1
            return False
        return True

    def store(self, X, thickness, ptr, cand):
        self.Xref = X.copy()
        self.thickness = thickness
        self.ptr, self.cand = ptr, cand
        self._unused = True
        self.builds += 1


@njit(cache=True)
def _moved(X, Xref, limit):
    # which vertices moved ``limit`` or more in some coordinate, and how many
    n = X.shape[0]
    fast = np.zeros(n, dtype=np.bool_)
    k = 0
    for i in range(n):
        for c in range(3):
            if abs(X[i, c] - Xref[i, c]) >= limit:
                fast[i] = True
        if fast[i]:
            k += 1
    return fast, k


def kept_lists(cache, X, thickness, patch, build):
    """A pass's candidate lists from ``cache`` (a :class:`ContactCandidates`
    or None): the kept ones, ``(ptr, cand, patch(fast))`` where a few
    vertices moved too far since they were built (``None`` for the patch
    where none did); or ones built now, ``(*build(), None)``, kept for the
    next passes; or None (no cache, or a cold pass: hash afresh)."""
    if cache is None:
        return None
    if cache.matches(X, thickness):
        # 0.9: room for the rounding of the grown boxes
        fast, k = _moved(X, cache.Xref, 0.9 * cache.skin)
        if k <= cache.max_patched:
            cache.used(patched=k > 0)
            return cache.ptr, cache.cand, (patch(fast) if k else None)
    if cache.build_now():
        ptr, cand = build()
        cache.store(X, thickness, ptr, cand)
        return ptr, cand, None
    return None

"""The dominance table of CIA's branch-and-bound (:mod:`solvers.rounding.cia._search`): a hash table of
explored nodes keyed by (level, current mode, quantised deficits), probed by :func:`memo_check_insert`.

It is a cache: forgetting an entry costs speed, never correctness.  So it starts small
(``2^FIRST_BITS`` slots, cheap to allocate and to touch for the many small instances) and the search
stops to grow it (:func:`grown_memo`, ``GROW_BITS`` more bits, entries rehashed) whenever half of its
slots are in use, up to a size set by the instance (:func:`max_bits`).  Only the key array is
zeroed; the other arrays are read only at slots whose key is set, so they are left uninitialised.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

FIRST_BITS = 10  # the first table: 2^10 slots
GROW_BITS = 3  # each growth multiplies the slots by 8
MAX_BITS = 18  # at most 2^18 slots (about 30 MB for M = 4)
HASH_MUL1 = -7046029254386353131  # 0x9E3779B97F4A7C15 as int64
HASH_MUL2 = 0x100000001B3


class Memo(NamedTuple):
    """Dominance table: one explored node per slot, keyed by (level, mode, quantised deficits)."""

    quantum: float  # deficits are quantised to this for hashing
    key: np.ndarray  # (S,) hash of the slot's node, 0: empty
    lev: np.ndarray  # (S,) its level
    mode: np.ndarray  # (S,) its current mode
    E: np.ndarray  # (S, M) its deficits
    peak: np.ndarray  # (S,) its prefix error
    sw: np.ndarray  # (S, M) its per-mode switch counts
    tot: np.ndarray  # (S,) its mode changes
    dw: np.ndarray  # (S,) its dwell time served (capped at the minimum up time)
    use: np.ndarray  # (S, 2M+1) its dominance vector (only with lim.extra; else (1, 2M+1))
    filled: np.ndarray  # (2,) int64: slots in use, and the count at which the search stops to grow the table


# Dominance (proof).  Let X and Y be nodes at the same level k with the same current mode c and
# the same deficits E (within 1e-14 of the horizon).  Every completion of Y (modes on k..N-1) is
# also a completion of X if X has used no more switches (per mode and in total, where limited)
# and has served at least as much of c's dwell time (capped at the dwell time itself): the
# constraints only look at these quantities.  The completion's future deficits are the same for
# X and Y, so its error is max(peak, future) and X's is no larger when peak_X <= peak_Y.  In the
# depth-first order X's subtree is finished before any other node of level k is visited, and all
# its pruning used incumbents no better than the current one; hence Y's subtree cannot contain a
# strictly better solution and Y is pruned.  Explored nodes are kept in a hash table keyed by
# (k, c, quantised E); it is a cache, so forgetting entries costs speed, never correctness.
# Run-time / mode constraints (lim.extra).  Allowed transitions and forbidden modes only look at
# (k, c) and the completion, which X and Y share.  The others look at the run length of c (max up
# time), the per-mode up times (total max up time) and the per-mode times since switched off (min
# down time), and the completion adds the same durations to X's and Y's values (floating-point
# addition is monotone).  So X admits every completion of Y if run_X <= run_Y, up_X <= up_Y (every
# mode) and min(off_X, D) >= min(off_Y, D) (every mode; capped: once D is served, more is worth
# nothing; if off_Y >= D - tol then min(off_X, D) >= min(off_Y, D) >= D - tol, so off_X >= D - tol,
# and below D the uncapped values compare).  These are the entries of the vector built by
# _filters.usage (entries of unset constraints are 0); X dominates iff use_X <= use_Y entrywise.


@njit(cache=True)
def memo_hash(k, c, e_row, quantum):
    """Hash of (level, mode, deficits quantised to ``quantum``); never 0 (0 marks an empty slot)."""
    h = np.int64(k) * np.int64(HASH_MUL1) + np.int64(c + 7)
    for i in range(e_row.shape[0]):
        q = np.int64(math.floor(e_row[i] / quantum + 0.5))
        h = (h ^ q) * np.int64(HASH_MUL2)
        h ^= h >> 29
    return h | np.int64(1)


@njit(cache=True)
def memo_check_insert(k, c, e_row, pk, sw_row, tot, dw, e_tol, cmp_sw, cmp_tot, extra, use, memo, salt):
    """True if an explored node dominates this one (level k, mode c, deficits e_row, prefix error pk,
    switches sw_row / tot, dwell dw, with ``extra`` dominance vector ``use``): prune.  Else remember
    it (``salt`` picks the slot to evict)."""
    quantum, mkey, mk, mc, mE, mpeak, msw, mtot, mdw, muse, filled = memo  # Memo field order
    m = e_row.shape[0]
    h = memo_hash(k, c, e_row, quantum)
    mask = mkey.shape[0] - 1
    base = h & mask
    empty = -1
    for probe in range(4):
        s = (base + probe) & mask
        if mkey[s] == 0:
            if empty < 0:
                empty = s
            continue
        if mkey[s] != h or mk[s] != k or mc[s] != c:
            continue
        same = True
        for i in range(m):
            if abs(mE[s, i] - e_row[i]) > e_tol:
                same = False
                break
        if not same:
            continue
        # same level, mode and deficits: does the stored node dominate?
        dom = mpeak[s] <= pk + e_tol and mdw[s] >= dw
        if dom and cmp_tot and mtot[s] > tot:
            dom = False
        if dom and cmp_sw:
            for i in range(m):
                if msw[s, i] > sw_row[i]:
                    dom = False
                    break
        if dom and extra:
            for q in range(use.shape[0]):
                if muse[s, q] > use[q]:
                    dom = False
                    break
        if dom:
            return True
        # does this node dominate the stored one?  then overwrite it
        rev = pk <= mpeak[s] and dw >= mdw[s]
        if rev and cmp_tot and tot > mtot[s]:
            rev = False
        if rev and cmp_sw:
            for i in range(m):
                if sw_row[i] > msw[s, i]:
                    rev = False
                    break
        if rev and extra:
            for q in range(use.shape[0]):
                if use[q] > muse[s, q]:
                    rev = False
                    break
        if rev and empty < 0:
            empty = s
    slot = empty if empty >= 0 else (base + (salt & 3)) & mask
    if mkey[slot] == 0:
        filled[0] += 1
    mkey[slot] = h
    mk[slot] = k
    mc[slot] = c
    for i in range(m):
        mE[slot, i] = e_row[i]
        msw[slot, i] = sw_row[i]
    mpeak[slot] = pk
    mtot[slot] = tot
    mdw[slot] = dw
    if extra:
        for q in range(use.shape[0]):
            muse[slot, q] = use[q]
    return False


def max_bits(n: int, m: int) -> int:
    """log2 of the largest table for N intervals and M modes (about 1024 slots per grid point and mode)."""
    return min(max(math.ceil(math.log2(n * m * 1024)), 12), MAX_BITS)


def new_memo(bits: int, top_bits: int, m: int, quantum: float, extra: bool) -> Memo:
    """An empty table of ``2^bits`` slots that asks to grow at half load unless ``bits >= top_bits``."""
    size = 1 << bits
    limit = size // 2 if bits < top_bits else size + 1
    return Memo(
        quantum=quantum,
        key=np.zeros(size, dtype=np.int64),
        lev=np.empty(size, dtype=np.int64),
        mode=np.empty(size, dtype=np.int64),
        E=np.empty((size, m)),
        peak=np.empty(size),
        sw=np.empty((size, m), dtype=np.int64),
        tot=np.empty(size, dtype=np.int64),
        dw=np.empty(size),
        use=np.empty((size if extra else 1, 2 * m + 1)),
        filled=np.array([0, limit], dtype=np.int64),
    )


@njit(cache=True)
def _rehash(old, new, extra):
    """Copy the entries of ``old`` into the empty larger table ``new`` (same hashes, same probing)."""
    _, okey, olev, omode, oE, opeak, osw, otot, odw, ouse, _ = old  # Memo field order
    _, nkey, nlev, nmode, nE, npeak, nsw, ntot, ndw, nuse, filled = new
    mask = nkey.shape[0] - 1
    for s in range(okey.shape[0]):
        h = okey[s]
        if h == 0:
            continue
        for probe in range(4):
            t = ((h & mask) + probe) & mask
            if nkey[t] == 0:
                nkey[t], nlev[t], nmode[t], npeak[t], ntot[t], ndw[t] = h, olev[s], omode[s], opeak[s], otot[s], odw[s]
                nE[t, :] = oE[s, :]
                nsw[t, :] = osw[s, :]
                if extra:
                    nuse[t, :] = ouse[s, :]
                filled[0] += 1
                break


def grown_memo(memo: Memo, top_bits: int, extra: bool) -> Memo:
    """A table ``GROW_BITS`` bits larger (at most ``top_bits``) holding the entries of ``memo``."""
    bits = min(int(memo.key.shape[0]).bit_length() - 1 + GROW_BITS, top_bits)
    new = new_memo(bits, top_bits, memo.E.shape[1], memo.quantum, extra)
    _rehash(memo, new, extra)
    return new

"""Compiled kernels for :mod:`tetpipe._flips` and :mod:`tetpipe.optimization` (numba, optional).

The dihedral quality of :func:`tetpipe._flips.tet_quality` is the inner loop of
every step of ``tp.optimize(mesh, "improve")``: whole-mesh evaluations, every
flip candidate, every trial point of the smoothers and of vertex insertion.  In
numpy each call builds a dozen (m, ...) temporaries, and insertion calls it on a
few dozen tets at a time, where the per-call overhead is everything.  Here it is
one loop per tet with no temporaries, over the threads numba runs (``prange``:
each tet is computed on its own, so the result does not depend on the number of
threads).

numba is an optional dependency (``pip install tetpipe[fast]``).  Without it, or
with ``TETPIPE_NO_NUMBA=1`` in the environment, :data:`ENABLED` is False and the
callers use their numpy code; both paths are tested.
"""

from __future__ import annotations

import os
import types

import numpy as np

try:  # numba is optional: the numpy code of _flips is the fallback
    if os.environ.get("TETPIPE_NO_NUMBA"):
        raise ImportError("TETPIPE_NO_NUMBA is set")
    import numba as _nb
except ImportError:  # pragma: no cover - exercised by the fallback tests through ENABLED
    _nb = None

#: whether the compiled kernels are used (tests switch it off to cover the numpy path)
ENABLED = _nb is not None

__all__ = ["ENABLED", "quality_points", "quality_indexed", "star_quality", "best_point", "Cavities"]


if _nb is not None:
    _jit = _nb.njit(cache=True, fastmath=False, nogil=True)
    _pjit = _nb.njit(cache=True, fastmath=False, nogil=True, parallel=True)
    _prange = _nb.prange

    def _renamed(f, suffix):
        """A copy of the plain function `f` under another qualified name.

        numba's on-disk cache (``cache=True``) names its files by the function's
        qualified name and line and does not key them on ``parallel``: compiling
        one function object both ways makes the second load the first's machine
        code from the cache (a threaded kernel that runs on one thread, or
        worse).  The copy shares the code object, so the body is written once.
        """
        g = types.FunctionType(f.__code__, f.__globals__, f.__name__ + suffix, f.__defaults__, f.__closure__)
        g.__qualname__ = f.__qualname__ + suffix
        return g

    @_jit
    def _ang(ax, ay, az, bx, by, bz):  # pragma: no cover - compiled
        """Dihedral angle (degrees) between two faces with unit outward normals a, b."""
        c = -(ax * bx + ay * by + az * bz)
        if c > 1.0:
            c = 1.0
        elif c < -1.0:
            c = -1.0
        return np.degrees(np.arccos(c))

    @_jit
    def _unit(x, y, z):  # pragma: no cover - compiled
        nn = np.sqrt(x * x + y * y + z * z)
        if nn < 1e-300:
            nn = 1e-300
        return x / nn, y / nn, z / nn

    @_jit
    def _q12(p0x, p0y, p0z, p1x, p1y, p1z, p2x, p2y, p2z, p3x, p3y, p3z, lo, hi):  # pragma: no cover - compiled
        """Quality of one tet from its corners' coordinates: the formula of _flips.tet_quality."""
        e1x, e1y, e1z = p1x - p0x, p1y - p0y, p1z - p0z
        e2x, e2y, e2z = p2x - p0x, p2y - p0y, p2z - p0z
        e3x, e3y, e3z = p3x - p0x, p3y - p0y, p3z - p0z
        # n1 = e2 x e3, n2 = e3 x e1, n3 = e1 x e2; the outward normals are n0, -n1, -n2, -n3
        n1x, n1y, n1z = e2y * e3z - e2z * e3y, e2z * e3x - e2x * e3z, e2x * e3y - e2y * e3x
        vol = e1x * n1x + e1y * n1y + e1z * n1z
        if not vol > 0.0:
            return -1.0
        n2x, n2y, n2z = e3y * e1z - e3z * e1y, e3z * e1x - e3x * e1z, e3x * e1y - e3y * e1x
        n3x, n3y, n3z = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        ax, ay, az = p2x - p1x, p2y - p1y, p2z - p1z
        bx, by, bz = p3x - p1x, p3y - p1y, p3z - p1z
        n0x, n0y, n0z = _unit(ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)
        n1x, n1y, n1z = _unit(-n1x, -n1y, -n1z)
        n2x, n2y, n2z = _unit(-n2x, -n2y, -n2z)
        n3x, n3y, n3z = _unit(-n3x, -n3y, -n3z)
        a01 = _ang(n0x, n0y, n0z, n1x, n1y, n1z)
        a02 = _ang(n0x, n0y, n0z, n2x, n2y, n2z)
        a03 = _ang(n0x, n0y, n0z, n3x, n3y, n3z)
        a12 = _ang(n1x, n1y, n1z, n2x, n2y, n2z)
        a13 = _ang(n1x, n1y, n1z, n3x, n3y, n3z)
        a23 = _ang(n2x, n2y, n2z, n3x, n3y, n3z)
        amin = min(a01, a02, a03, a12, a13, a23)
        amax = max(a01, a02, a03, a12, a13, a23)
        q1, q2 = amin / lo, (180.0 - amax) / (180.0 - hi)
        return q1 if q1 < q2 else q2

    @_jit
    def _q1(p, lo, hi):  # pragma: no cover - compiled
        """Quality of one tet with corners p (4, 3)."""
        return _q12(
            p[0, 0],
            p[0, 1],
            p[0, 2],
            p[1, 0],
            p[1, 1],
            p[1, 2],
            p[2, 0],
            p[2, 1],
            p[2, 2],
            p[3, 0],
            p[3, 1],
            p[3, 2],
            lo,
            hi,
        )

    def _quality_points(P, lo, hi):  # pragma: no cover - compiled
        m = P.shape[0]
        out = np.empty(m)
        for t in _prange(m):
            out[t] = _q1(P[t], lo, hi)
        return out

    def _quality_indexed(points, tets, lo, hi):  # pragma: no cover - compiled
        m = tets.shape[0]
        out = np.empty(m)
        for t in _prange(m):
            a, b, c, d = tets[t, 0], tets[t, 1], tets[t, 2], tets[t, 3]
            out[t] = _q12(
                points[a, 0],
                points[a, 1],
                points[a, 2],
                points[b, 0],
                points[b, 1],
                points[b, 2],
                points[c, 0],
                points[c, 1],
                points[c, 2],
                points[d, 0],
                points[d, 1],
                points[d, 2],
                lo,
                hi,
            )
        return out

    # one body, two compilations: threaded (prange) and one-thread (prange runs as range)
    _quality_points_parallel = _pjit(_renamed(_quality_points, "_parallel"))
    _quality_points_serial = _jit(_quality_points)
    _quality_indexed_parallel = _pjit(_renamed(_quality_indexed, "_parallel"))
    _quality_indexed_serial = _jit(_quality_indexed)

    @_jit
    def _star_quality(fp, xs, lo, hi):  # pragma: no cover - compiled
        c, f = xs.shape[0], fp.shape[0]
        out = np.empty(c)
        for i in range(c):
            worst = 1e300
            for j in range(f):
                q = _q12(
                    fp[j, 0, 0],
                    fp[j, 0, 1],
                    fp[j, 0, 2],
                    fp[j, 1, 0],
                    fp[j, 1, 1],
                    fp[j, 1, 2],
                    fp[j, 2, 0],
                    fp[j, 2, 1],
                    fp[j, 2, 2],
                    xs[i, 0],
                    xs[i, 1],
                    xs[i, 2],
                    lo,
                    hi,
                )
                if q < worst:
                    worst = q
                if worst < -0.5:  # inverted: nothing can be worse
                    break
            out[i] = worst
        return out


    @_jit
    def _star1(fp, x, y, z, lo, hi):  # pragma: no cover - compiled
        """Worst quality of the tets joining the point (x, y, z) to the faces fp (f, 3, 3)."""
        worst = 1e300
        for j in range(fp.shape[0]):
            q = _q12(
                fp[j, 0, 0], fp[j, 0, 1], fp[j, 0, 2], fp[j, 1, 0], fp[j, 1, 1], fp[j, 1, 2],
                fp[j, 2, 0], fp[j, 2, 1], fp[j, 2, 2], x, y, z, lo, hi,
            )  # fmt: skip
            if q < worst:
                worst = q
            if worst < -0.5:
                break
        return worst

    @_jit
    def _pw_leaf(a, s, n):  # pragma: no cover - compiled
        """numpy's pairwise sum of a[s : s + n] for n <= 128 (its unrolled block)."""
        if n < 8:
            res = 0.0
            for i in range(n):
                res += a[s + i]
            return res
        r0, r1, r2, r3 = a[s], a[s + 1], a[s + 2], a[s + 3]
        r4, r5, r6, r7 = a[s + 4], a[s + 5], a[s + 6], a[s + 7]
        i = 8
        while i < n - (n % 8):
            r0 += a[s + i]
            r1 += a[s + i + 1]
            r2 += a[s + i + 2]
            r3 += a[s + i + 3]
            r4 += a[s + i + 4]
            r5 += a[s + i + 5]
            r6 += a[s + i + 6]
            r7 += a[s + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[s + i]
            i += 1
        return res

    @_jit
    def _pw1(a, s, n):  # pragma: no cover - compiled
        if n <= 128:
            return _pw_leaf(a, s, n)
        n2 = n // 2
        n2 -= n2 % 8
        return _pw_leaf(a, s, n2) + _pw_leaf(a, s + n2, n - n2)

    @_jit
    def _pw2(a, s, n):  # pragma: no cover - compiled
        if n <= 128:
            return _pw_leaf(a, s, n)
        n2 = n // 2
        n2 -= n2 % 8
        return _pw1(a, s, n2) + _pw1(a, s + n2, n - n2)

    @_jit
    def _pairwise(a, s, n):  # pragma: no cover - compiled
        """numpy's pairwise sum (``add.reduce`` of a contiguous run) of a[s : s + n], n <= :data:`BEST_POINT_MAX_FACES`.

        The same additions in the same order (numba's cache does not take recursive
        functions, so the recursion is unrolled three levels deep).
        """
        if n <= 128:
            return _pw_leaf(a, s, n)
        n2 = n // 2
        n2 -= n2 % 8
        return _pw2(a, s, n2) + _pw2(a, s + n2, n - n2)

    @_jit
    def _sum3(a, b, c):  # pragma: no cover - compiled
        """numpy's ``add.reduce`` of three contiguous values (in order)."""
        return (a + b) + c

    @_jit
    def _best_point(fp, seed, mid, dirs, lo, hi):  # pragma: no cover - compiled
        """:func:`tetpipe._flips._best_point` with the random directions `dirs` (4, 16, 3) drawn: the same arithmetic."""
        f = fp.shape[0]
        el = np.empty(f)
        ideal = np.zeros(3)
        for j in range(f):
            cx = (fp[j, 0, 0] + fp[j, 1, 0] + fp[j, 2, 0]) / 3.0
            cy = (fp[j, 0, 1] + fp[j, 1, 1] + fp[j, 2, 1]) / 3.0
            cz = (fp[j, 0, 2] + fp[j, 1, 2] + fp[j, 2, 2]) / 3.0
            ax, ay, az = fp[j, 1, 0] - fp[j, 0, 0], fp[j, 1, 1] - fp[j, 0, 1], fp[j, 1, 2] - fp[j, 0, 2]
            bx, by, bz = fp[j, 2, 0] - fp[j, 0, 0], fp[j, 2, 1] - fp[j, 0, 1], fp[j, 2, 2] - fp[j, 0, 2]
            nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            nn = np.sqrt(_sum3(nx * nx, ny * ny, nz * nz))
            if nn < 1e-300:
                nn = 1e-300
            nx, ny, nz = nx / nn, ny / nn, nz / nn
            e = np.empty(3)
            for k in range(3):
                k1 = (k + 1) % 3
                dx = fp[j, k, 0] - fp[j, k1, 0]
                dy = fp[j, k, 1] - fp[j, k1, 1]
                dz = fp[j, k, 2] - fp[j, k1, 2]
                e[k] = np.sqrt(_sum3(dx * dx, dy * dy, dz * dz))
            el[j] = _sum3(e[0], e[1], e[2]) / 3.0
            h = np.sqrt(2.0 / 3.0) * el[j]
            ideal[0] += cx + nx * h
            ideal[1] += cy + ny * h
            ideal[2] += cz + nz * h
        for k in range(3):
            ideal[k] = ideal[k] / f
        best_q, bx_, by_, bz_ = -np.inf, 0.0, 0.0, 0.0
        found = False
        for c in range(9):
            base = seed if c < 5 else mid
            al = 0.25 * c if c < 5 else 0.25 * (c - 4)
            x = base[0] + al * (ideal[0] - base[0])
            y = base[1] + al * (ideal[1] - base[1])
            z = base[2] + al * (ideal[2] - base[2])
            q = _star1(fp, x, y, z, lo, hi)
            if not found or q > best_q or (q != q and best_q == best_q):
                best_q, bx_, by_, bz_ = q, x, y, z
                found = True
        h = _pairwise(el, 0, f) / f
        steps = (0.2, 0.1, 0.05, 0.02)
        for si in range(4):
            sh = steps[si] * h
            kq, kx, ky, kz = -np.inf, 0.0, 0.0, 0.0
            first = True
            for d in range(16):
                dx, dy, dz = dirs[si, d, 0], dirs[si, d, 1], dirs[si, d, 2]
                nn = np.sqrt(_sum3(dx * dx, dy * dy, dz * dz))
                x = bx_ + sh * dx / nn
                y = by_ + sh * dy / nn
                z = bz_ + sh * dz / nn
                q = _star1(fp, x, y, z, lo, hi)
                if first or q > kq or (q != q and kq == kq):
                    kq, kx, ky, kz = q, x, y, z
                    first = False
            if kq > best_q:
                best_q, bx_, by_, bz_ = kq, kx, ky, kz
        return best_q, bx_, by_, bz_


    @_jit
    def _cavity(prot, nbr, cc, r2, used, t, x0, x1, x2, cap, seen, stamp):  # pragma: no cover - compiled
        """Bowyer-Watson cavity of the point x from tet t (the order of :func:`tetpipe._flips._cavity`); -1: > cap."""
        cav = np.empty(cap + 1, np.int64)
        stack = np.empty(cap + 1, np.int64)
        cav[0], stack[0] = t, t
        nc, ns = 1, 1
        seen[t] = stamp
        while ns > 0:
            ns -= 1
            u = stack[ns]
            for f in range(4):
                if prot[u, f]:
                    continue
                w = nbr[u, f]
                if seen[w] == stamp:
                    continue
                seen[w] = stamp
                dx, dy, dz = x0 - cc[w, 0], x1 - cc[w, 1], x2 - cc[w, 2]
                if not used[w] and (dx * dx + dy * dy) + dz * dz < r2[w] * (1 - 1e-9):
                    cav[nc] = w
                    nc += 1
                    if nc > cap:
                        return cav, -1
                    stack[ns] = w
                    ns += 1
        return cav, nc


#: the most faces :func:`best_point` sums as numpy does (three levels of pairwise halving above 128)
BEST_POINT_MAX_FACES = 900

#: below this many tets one thread does it: starting the thread pool costs more (and, on a
#: loaded machine, waiting for a descheduled thread at the join costs much more)
PARALLEL_MIN = 50_000


def quality_points(P: np.ndarray, target: tuple[float, float]) -> np.ndarray:
    """(m,) :func:`tetpipe._flips.tet_quality` of tets with corners `P` (m, 4, 3)."""
    P = np.ascontiguousarray(P, dtype=np.float64).reshape(-1, 4, 3)
    f = _quality_points_parallel if len(P) >= PARALLEL_MIN else _quality_points_serial
    return f(P, float(target[0]), float(target[1]))


def quality_indexed(points: np.ndarray, tets: np.ndarray, target: tuple[float, float]) -> np.ndarray:
    """(m,) quality of ``points[tets]`` without building the (m, 4, 3) corner array."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    tt = np.ascontiguousarray(tets, dtype=np.int64).reshape(-1, 4)
    f = _quality_indexed_parallel if len(tt) >= PARALLEL_MIN else _quality_indexed_serial
    return f(pts, tt, float(target[0]), float(target[1]))


def star_quality(fp: np.ndarray, xs: np.ndarray, target: tuple[float, float]) -> np.ndarray:
    """(c,) worst quality of the tets joining each point `xs` (c, 3) to the faces `fp` (f, 3, 3)."""
    fp = np.ascontiguousarray(fp, dtype=np.float64).reshape(-1, 3, 3)
    xs = np.ascontiguousarray(xs, dtype=np.float64).reshape(-1, 3)
    return _star_quality(fp, xs, float(target[0]), float(target[1]))


def best_point(
    fp: np.ndarray, seed: np.ndarray, mid: np.ndarray, dirs: np.ndarray, target: tuple[float, float]
) -> tuple[float, np.ndarray]:
    """:func:`tetpipe._flips._best_point` in one compiled call, given its random directions `dirs` (4, 16, 3).

    The same blends and pattern search in the same floating-point operations
    (numpy's summation orders included), so the same point comes out.
    """
    fp = np.ascontiguousarray(fp, dtype=np.float64).reshape(-1, 3, 3)
    if len(fp) > BEST_POINT_MAX_FACES:
        raise ValueError(f"best_point takes at most {BEST_POINT_MAX_FACES} faces, got {len(fp)}")
    q, x, y, z = _best_point(
        fp,
        np.ascontiguousarray(seed, dtype=np.float64),
        np.ascontiguousarray(mid, dtype=np.float64),
        np.ascontiguousarray(dirs, dtype=np.float64),
        float(target[0]),
        float(target[1]),
    )
    return float(q), np.array([x, y, z])


class Cavities:
    """Bowyer-Watson cavities on one tet set, compiled (:func:`tetpipe._flips._cavity` in one call each).

    Holds the seen-marks of the tets across calls (a stamp per call), so that a
    call costs the cavity's size, not the tet set's.
    """

    def __init__(self, prot: np.ndarray, nbr: np.ndarray, cc: np.ndarray, r2: np.ndarray, used: np.ndarray) -> None:
        self.prot, self.nbr = np.ascontiguousarray(prot), np.ascontiguousarray(nbr)
        self.cc, self.r2, self.used = np.ascontiguousarray(cc), np.ascontiguousarray(r2), used
        self.seen = np.zeros(len(r2), np.int64)
        self.stamp = 0

    def __call__(self, t: int, x: np.ndarray, cap: int) -> np.ndarray | None:
        """The cavity of the point `x` grown from tet `t` (tet indices), or None when it has more than `cap` tets."""
        self.stamp += 1
        cav, n = _cavity(
            self.prot, self.nbr, self.cc, self.r2, self.used, int(t),
            float(x[0]), float(x[1]), float(x[2]), int(cap), self.seen, self.stamp,
        )  # fmt: skip
        return None if n < 0 else cav[:n]

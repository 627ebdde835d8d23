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

__all__ = ["ENABLED", "quality_points", "quality_indexed", "star_quality"]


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

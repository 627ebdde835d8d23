"""The paper's models (and the Fig. 8 cube), registered by name in :data:`MODELS`.

A new model is one factory here returning an :class:`~tetpipe.geometry.Assembly`,
decorated with ``@register_model("name")``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from manifold3d import CrossSection, Error, Manifold, Mesh64

from .._kernels.shells import enclosed_volume
from .._manifold import even_odd
from .._typing import FloatArray, IntArray
from ..errors import GeometryError
from .model import Assembly, Part

__all__ = ["MODELS", "register_model"]


# ---------------------------------------------------------------------------- models
ModelFactory = Callable[..., Assembly]
MODELS: dict[str, ModelFactory] = {}


def register_model(name: str) -> Callable[[ModelFactory], ModelFactory]:
    """Decorator adding a factory to :data:`MODELS` under `name`."""

    def deco(fn: ModelFactory) -> ModelFactory:
        MODELS[name] = fn
        return fn

    return deco


def _rounded_rect(x0: float, y0: float, x1: float, y1: float, r: float, n_arc: int) -> FloatArray:
    """(k, 2) counter-clockwise outline of a rectangle with corner radius `r` (n_arc segments per corner)."""
    if r <= 0:
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)
    cs = [(x1 - r, y0 + r, -np.pi / 2), (x1 - r, y1 - r, 0.0), (x0 + r, y1 - r, np.pi / 2), (x0 + r, y0 + r, np.pi)]
    pts = []
    for cx, cy, a0 in cs:
        t = a0 + np.linspace(0, np.pi / 2, n_arc + 1)
        pts.append(np.c_[cx + r * np.cos(t), cy + r * np.sin(t)])
    return np.concatenate(pts)


def _band(c0: int, c1: int, n: int, flip: bool) -> IntArray:
    """Triangles of the quad band from circle block `c0` to `c1` (vertex offsets), one diagonal per quad.

    `flip` picks the other diagonal; the two solids sharing a band pass opposite
    `flip` so both use the same diagonal (coincident faces, identical triangles).
    """
    j = np.arange(n)
    a0, a1 = c0 + j, c0 + (j + 1) % n
    b0, b1 = c1 + j, c1 + (j + 1) % n
    if not flip:
        return np.concatenate([np.stack([a0, a1, b1], 1), np.stack([a0, b1, b0], 1)])
    return np.concatenate([np.stack([a0, a1, b0], 1), np.stack([a1, b1, b0], 1)])


def _ring_mesh(circles: Sequence[FloatArray], ids: Sequence[int]) -> tuple[FloatArray, IntArray]:
    """Closed ring solid from 4 circles (each (n, 3), same angular order): 4 quad bands.

    Band ``j`` joins circle ``j`` to circle ``j + 1`` (cyclically).  `ids` are
    global circle numbers: a band's diagonals depend on them only, so two
    segments sharing a band triangulate it identically and their union is exact.
    Used for the thick-walled sweep and revolve segments of the Klein bottle.
    """
    n = len(circles[0])
    pts = np.concatenate(circles)
    t = np.concatenate([_band(b * n, ((b + 1) % 4) * n, n, ids[b] > ids[(b + 1) % 4]) for b in range(4)])
    t = t.astype(np.int64)
    if enclosed_volume(pts, t) < 0:
        t = t[:, ::-1]
    return pts, t


def _manifold(pts: FloatArray, tris: IntArray) -> Manifold:
    m = Manifold(Mesh64(vert_properties=np.ascontiguousarray(pts), tri_verts=np.ascontiguousarray(tris, np.uint64)))
    if m.status() != Error.NoError:  # pragma: no cover - construction bug
        raise GeometryError(f"internal: a model piece is not a manifold ({m.status().name})")
    return m


def _extrude(cs: CrossSection, height: float, z0: float = 0.0) -> Manifold:
    return Manifold.extrude(cs, height).translate([0.0, 0.0, z0])


# ------------------------------------------------------------------ cube
@register_model("cube")
def cube(side: float = 2.0, *, marker: int = 1) -> Assembly:
    """The paper's Fig. 8 cube: ``[0, side]^3`` (side 2), one part."""
    return Assembly([Part("cube", Manifold.cube([side, side, side]), marker, 1)], name="cube")


# ------------------------------------------------------------------ C magnet
@register_model("c-magnet")
def c_magnet(
    width: float = 10.0,
    height: float = 8.0,
    leg: float = 2.0,
    depth: float = 2.0,
    gap: float = 1.0,
    outer_radius: float = 1.5,
    inner_radius: float = 0.6,
    coil_height: float = 2.4,
    coil_thickness: float = 0.8,
    n_arc: int = 6,
) -> Assembly:
    """A C-type magnet core with rounded transitions and a coil around its back leg.

    The core is the C profile (outer and inner outlines with rounded corners,
    an air gap of `gap` cut through the front leg) extruded by `depth`; the coil
    is a rounded rectangular ring whose inner faces lie on the back leg, so the
    two parts share an interface.  Rounded corners follow the paper's second
    recommendation (denser vertices at transitions, Fig. 10); `n_arc` segments
    per corner.

    Parts: ``core`` (marker 1, region 1), ``coil`` (marker 2, region 2).
    """
    W, H, t, D = width, height, leg, depth
    if not (0 < 2 * t < min(W, H) and gap < H - 2 * t and coil_height < H - 2 * t - 2 * inner_radius):
        raise GeometryError("c-magnet: inconsistent dimensions (leg, gap and coil must fit the core)")
    outer = _rounded_rect(0, 0, W, H, outer_radius, n_arc)
    inner = _rounded_rect(t, t, W - t, H - t, inner_radius, n_arc)
    prof = CrossSection([outer]) - CrossSection([inner])
    cut = CrossSection(
        [
            np.array(
                [
                    [W - t, (H - gap) / 2],
                    [W + t, (H - gap) / 2],
                    [W + t, (H + gap) / 2],
                    [W - t, (H + gap) / 2],
                ]
            )
        ]
    )
    core = _extrude(prof - cut, D)
    c = coil_thickness
    ring = CrossSection([_rounded_rect(-c, -c, t + c, D + c, c, n_arc)]) - CrossSection(
        [_rounded_rect(0, 0, t, D, 0, 1)]
    )
    # profile in (x, z), extruded along y: rotate the z-extrusion by +90 deg about x
    coil = Manifold.extrude(ring, coil_height).rotate([90.0, 0.0, 0.0]).translate([0.0, (H + coil_height) / 2, 0.0])
    return Assembly([Part("core", core, 1, 1), Part("coil", coil, 2, 2)], name="c-magnet")


# ------------------------------------------------------------------ capacitor
@register_model("capacitor")
def capacitor(
    length: float = 0.020,
    width: float = 0.020,
    thickness: float = 0.001,
    separation: float = 0.004,
    margin: tuple[float, float, float] = (0.010, 0.010, 0.008),
) -> Assembly:
    """The paper's parallel-plate capacitor in cm: two plates (volume holes) in an air box.

    The plates span ``x, y`` in ``[-length/2, length/2] x [-width/2, width/2]``, so
    by default they end at x = 0.010 cm and the paper's section plane x = 0.011 cm
    lies 0.001 cm beyond them; `separation` is the gap between their inner faces.
    Plate surfaces carry marker 1 (upper, z > 0) and 2 (lower) for Dirichlet data;
    the air is region 1, its box faces marker 3.
    """
    L, Wd, T, S = length, width, thickness, separation
    plate = Manifold.cube([L, Wd, T])
    upper = plate.translate([-L / 2, -Wd / 2, S / 2])
    lower = plate.translate([-L / 2, -Wd / 2, -S / 2 - T])
    asm = Assembly(
        [Part("upper plate", upper, 1, 0, hole=True), Part("lower plate", lower, 2, 0, hole=True)], name="capacitor"
    )
    return asm.with_air(margin, attribute=1, marker=3)


# ------------------------------------------------------------------ PM motor
def _arc_pts(r: float, k0: int, k1: int, n: int) -> FloatArray:
    """Points of the circle of radius `r` at grid angles ``2 pi k / n`` for k = k0..k1."""
    k = np.arange(k0, k1 + 1)
    t = 2 * np.pi * k / n
    return np.c_[r * np.cos(t), r * np.sin(t)]


def _sector(r0: float, r1: float, k0: int, k1: int, n: int) -> CrossSection:
    """Annular sector between radii r0 < r1 over grid angles k0..k1 (counter-clockwise)."""
    return CrossSection([np.concatenate([_arc_pts(r1, k0, k1, n), _arc_pts(r0, k0, k1, n)[::-1]])])


@register_model("pm-motor")
def pm_motor(
    stator_outer: float = 10.0,
    stator_inner: float = 6.0,
    rotor_outer: float = 5.7,
    rotor_yoke: float = 4.2,
    shaft_radius: float = 1.5,
    magnet_outer: float = 5.5,
    length: float = 2.0,
    n_slots: int = 24,
    slot_depth: float = 2.4,
    slot_width: float = 1.0,
    n_poles: int = 4,
    pole_arc: float = 0.5,
    magnet_arc: float = 0.34,
    n_grid: int = 96,
) -> Assembly:
    """An electrical machine with permanent-magnet supplementary poles (after Zhao et al. 2012).

    A slotted stator; a rotor whose yoke carries `n_poles` salient main poles;
    between neighbouring main poles a permanent magnet sits on the yoke (each
    magnet its own part); a shaft in the rotor bore; and the air gap (with the
    inter-polar spaces) as its own region.  All profiles are built in 2D on one
    angular grid of `n_grid` steps, so touching arcs share vertices exactly, and
    extruded by `length`.  `pole_arc` and `magnet_arc` are fractions of the pole
    pitch.

    Parts (marker = region): ``stator`` 1, ``rotor`` 2, ``shaft`` 3, ``air gap`` 4,
    ``magnet 1..n_poles`` 5, 6, ...
    """
    n = n_grid
    if n % n_poles or n % n_slots:
        raise GeometryError("pm-motor: `n_grid` must be a multiple of `n_poles` and `n_slots`")
    if not (shaft_radius < rotor_yoke < magnet_outer < rotor_outer < stator_inner < stator_outer):
        raise GeometryError("pm-motor: radii must increase: shaft < yoke < magnet < rotor < stator inner < outer")
    pitch = n // n_poles
    kp = max(1, round(pole_arc * pitch / 2))
    km = max(1, round(magnet_arc * pitch / 2))
    if kp + km >= pitch // 2:
        raise GeometryError("pm-motor: `pole_arc` + `magnet_arc` must leave a gap between pole and magnet")
    disc = lambda r: CrossSection([_arc_pts(r, 0, n - 1, n)])  # noqa: E731
    yoke = disc(rotor_yoke) - disc(shaft_radius)
    poles = [_sector(rotor_yoke, rotor_outer, p * pitch - kp, p * pitch + kp, n) for p in range(n_poles)]
    rotor = CrossSection.batch_boolean([yoke, *poles], _union_op())
    mags = [
        _sector(rotor_yoke, magnet_outer, p * pitch + pitch // 2 - km, p * pitch + pitch // 2 + km, n)
        for p in range(n_poles)
    ]
    shaft = disc(shaft_radius)
    # stator: outer circle and a bore outline of tooth arcs and slot outlines, built
    # vertex by vertex so the tooth arcs are exactly the air gap's outline
    sp = n // n_slots
    if sp < 3:
        raise GeometryError("pm-motor: `n_grid` must give at least 3 grid steps per slot pitch")
    w0 = stator_inner * np.sin(2 * np.pi / n)
    w1 = max(slot_width / 2, w0)
    d = slot_depth
    local = np.array([[0.25 * d, w0], [0.4 * d, w1], [d - w1, w1], [d, 0.4 * w1]])
    bore = []
    for s in range(n_slots):
        kc = s * sp + sp // 2  # slot centre on the grid
        a = 2 * np.pi * kc / n
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        half = local.copy()
        half[:, 0] += stator_inner * np.cos(2 * np.pi / n)
        walls = np.concatenate([half * [1, -1], (half * [1, 1])[::-1]]) @ rot.T
        bore.append(_arc_pts(stator_inner, kc - 1, kc - 1, n))
        bore.append(walls)
        k_next = (s + 1) * sp + sp // 2
        bore.append(_arc_pts(stator_inner, kc + 1, k_next - 2, n))
    bore_pts = np.concatenate(bore)
    stator = even_odd([_arc_pts(stator_outer, 0, n - 1, n), bore_pts[::-1]])
    solid_rotor = CrossSection.batch_boolean([rotor, shaft, *mags], _union_op())
    air = disc(stator_inner) - solid_rotor
    L = length
    parts = [
        Part("stator", _extrude(stator, L), 1, 1),
        Part("rotor", _extrude(rotor, L), 2, 2),
        Part("shaft", _extrude(shaft, L), 3, 3),
        Part("air gap", _extrude(air, L), 4, 4),
    ]
    parts += [Part(f"magnet {i + 1}", _extrude(m, L), 5 + i, 5 + i) for i, m in enumerate(mags)]
    return Assembly(parts, name="pm-motor")


def _union_all(solids: Sequence[Manifold]) -> Manifold:
    """Union by pairwise ``+`` in a balanced tree.

    Unlike ``batch_boolean``, which may just compose solids whose bounding boxes
    merely touch, ``+`` merges faces shared exactly (ring segments of a sweep).
    """
    items = list(solids)
    while len(items) > 1:
        nxt = [items[i] + items[i + 1] for i in range(0, len(items) - 1, 2)]
        if len(items) % 2:
            nxt.append(items[-1])
        items = nxt
    return items[0]


def _union_op() -> Any:
    from manifold3d import OpType

    return OpType.Add


# ------------------------------------------------------------------ Klein bottle
def _line(
    p0: Sequence[float], p1: Sequence[float]
) -> tuple[Callable[[FloatArray], FloatArray], Callable[[FloatArray], FloatArray], float]:
    """Straight piece from `p0` to `p1` as (point(s), tangent(s), length), s in [0, 1]."""
    a, b = np.asarray(p0, np.float64), np.asarray(p1, np.float64)
    L = float(np.linalg.norm(b - a))
    d = (b - a) / L
    return (lambda s: a + s[:, None] * (b - a)), (lambda s: np.tile(d, (len(s), 1))), L


def _arc(
    c: Sequence[float], r: float, a0: float, a1: float
) -> tuple[Callable[[FloatArray], FloatArray], Callable[[FloatArray], FloatArray], float]:
    """Circular piece about `c` of radius `r` from angle `a0` to `a1` (radians)."""
    cx, cy = c
    sg = np.sign(a1 - a0)

    def f(s: FloatArray) -> FloatArray:
        t = a0 + (a1 - a0) * s
        return np.c_[cx + r * np.cos(t), cy + r * np.sin(t)]

    def df(s: FloatArray) -> FloatArray:
        t = a0 + (a1 - a0) * s
        return sg * np.c_[-np.sin(t), np.cos(t)]

    return f, df, abs(a1 - a0) * r


def _samples(pieces: Sequence[tuple[Any, Any, float]], ds: float) -> tuple[FloatArray, FloatArray, IntArray]:
    """Sample tangent-continuous pieces about every `ds`: points (k, 2), unit tangents (k, 2), piece of each."""
    pts, tans, which = [], [], []
    for i, (f, df, L) in enumerate(pieces):
        k = max(2, int(np.ceil(L / ds)))
        s = np.linspace(0.0, 1.0, k + 1)
        if i > 0:
            s = s[1:]
        pts.append(f(s))
        d = df(s)
        tans.append(d / np.linalg.norm(d, axis=1, keepdims=True))
        which.append(np.full(len(s), i))
    return np.concatenate(pts), np.concatenate(tans), np.concatenate(which)


@register_model("klein-bottle")
def klein_bottle(
    body_radius: float = 1.0,
    neck_radius: float = 0.25,
    wall: float = 0.08,
    height: float = 3.0,
    shoulder: float = 0.5,
    reach: float = 2.2,
    pierce_height: float = 1.0,
    n_around: int = 20,
    ds: float = 0.08,
) -> Assembly:
    """A thick-walled Klein-bottle-shaped solid: the neck passes back through the body wall.

    The body is a wall of thickness `wall` around a meridian curve revolved about
    the z axis: the inner neck rising inside the body, the bottom fold (half a
    torus) and the bulb narrowing to the neck at `height`.  The neck is a swept
    tube of the same wall leaving the top, arching over to x = `reach`, coming down,
    turning inward at `pierce_height`, passing through the body wall and turning
    down into the inner neck.  Where it passes the wall, the neck's channel is cut
    through it.  Ring solids of consecutive samples share their end faces vertex
    for vertex, so the union is exact; the result is one valid closed 2-manifold.
    `n_around` vertices per ring, samples about every `ds` along the curves.

    Parts: ``klein bottle`` (marker 1, region 1).
    """
    rn, rb, t, n = neck_radius, body_radius, wall, n_around
    if n % 2:
        raise GeometryError("klein-bottle: `n_around` must be even")
    if not (0 < t < rn < rb and reach > rb + 2 * rn + t):
        raise GeometryError("klein-bottle: need 0 < wall < neck_radius < body_radius and the neck clear of the body")
    rho = (rb - rn) / 2  # bottom fold radius
    r2 = 0.4 * pierce_height  # bend into the inner neck
    zf = 0.5 * (pierce_height - r2)  # fold centre height
    za = pierce_height - r2  # top of the inner neck
    ztop = height

    # the bulb: straight body, shoulder arc, straight slope, neck arc, straight neck.
    # Lines and arcs only: consecutive facets either lie in one plane exactly or
    # turn by a clear angle (TetGen treats nearly coplanar facets as coplanar).
    phi, Rs, Rn = np.pi / 3, shoulder, 0.3 * shoulder / 0.5
    lam = (rb - rn - (Rs + Rn) * (1 - np.cos(phi))) / np.sin(phi)
    z2 = ztop - 0.5
    z1 = z2 - (Rs + Rn) * np.sin(phi) - lam * np.cos(phi)
    if not (lam > 0 and z1 > pierce_height + rn + t):
        raise GeometryError("klein-bottle: the shoulder does not fit between the pierce height and the top")
    b_end = (rb - Rs * (1 - np.cos(phi)), z1 + Rs * np.sin(phi))
    d_start = (rn + Rn * (1 - np.cos(phi)), z2 - Rn * np.sin(phi))
    P, T, _ = _samples(
        [
            _line((rn, za), (rn, zf)),
            _arc((rn + rho, zf), rho, np.pi, 2 * np.pi),
            _line((rb, zf), (rb, z1)),
            _arc((rb - Rs, z1), Rs, 0.0, phi),
            _line(b_end, d_start),
            _arc((rn + Rn, z2), Rn, np.pi + phi, np.pi),
            _line((rn, z2), (rn, ztop)),
        ],
        ds,
    )
    N = np.c_[T[:, 1], -T[:, 0]]  # meridian normal (outward on the bulb)
    ang = 2 * np.pi * np.arange(n) / n
    cos, sin = np.cos(ang), np.sin(ang)

    def hring(r: float, z: float) -> FloatArray:
        return np.c_[r * cos, r * sin, np.full(n, z)]

    A = [hring(*(p - 0.5 * t * q)) for p, q in zip(P, N)]
    B = [hring(*(p + 0.5 * t * q)) for p, q in zip(P, N)]
    # circle ids: A[k] = 2k, B[k] = 2k + 1; the neck's rings follow
    m = len(P)
    pieces = [
        _manifold(*_ring_mesh([A[k], B[k], B[k + 1], A[k + 1]], [2 * k, 2 * k + 1, 2 * k + 3, 2 * k + 2]))
        for k in range(m - 1)
    ]

    # the neck, in the xz plane
    X, h1, r3, zp = reach, 0.3, 0.4, pierce_height
    Q, TQ, piece_of = _samples(
        [
            _line((0.0, ztop), (0.0, ztop + h1)),
            _arc((X / 2, ztop + h1), X / 2, np.pi, 0.0),
            _line((X, ztop + h1), (X, zp + r3)),
            _arc((X - r3, zp + r3), r3, 0.0, -np.pi / 2),
            _line((X - r3, zp), (r2, zp)),
            _arc((r2, zp - r2), r2, np.pi / 2, np.pi),
        ],
        ds,
    )
    e2 = np.array([0.0, 1.0, 0.0])
    C3 = np.c_[Q[:, 0], np.zeros(len(Q)), Q[:, 1]]
    T3 = np.c_[TQ[:, 0], np.zeros(len(Q)), TQ[:, 1]]
    E1 = np.cross(e2, T3)

    def sring(i: int, r: float) -> FloatArray:
        return C3[i] + r * (cos[:, None] * E1[i] + sin[:, None] * e2)

    Ri = [sring(i, rn - t / 2) for i in range(len(Q))]
    Ro = [sring(i, rn + t / 2) for i in range(len(Q))]
    # the end rings are the body's rings, vertex for vertex (the last one seen from below)
    Ri[0], Ro[0] = A[-1], B[-1]
    perm = (n // 2 - np.arange(n)) % n
    Ri[-1], Ro[-1] = B[0][perm], A[0][perm]
    nq = len(Q)
    iid = [2 * m + 2 * i for i in range(nq)]
    oid = [2 * m + 2 * i + 1 for i in range(nq)]
    iid[0], oid[0] = 2 * (m - 1), 2 * (m - 1) + 1
    iid[-1], oid[-1] = 1, 0
    pieces += [
        _manifold(*_ring_mesh([Ri[i], Ro[i], Ro[i + 1], Ri[i + 1]], [iid[i], oid[i], oid[i + 1], iid[i + 1]]))
        for i in range(nq - 1)
    ]
    # the body is cut by a cylinder of the neck's mid-wall radius where the neck
    # passes: its surface lies inside the neck wall, so nothing coincides
    body = _union_all(pieces[: m - 1])
    x0, x1 = rb - 3 * t - rn, rb + 3 * t + rn
    cut = Manifold.cylinder(x1 - x0, rn, rn, 4 * n).rotate([0.0, 90.0, 0.0]).translate([x0, 0.0, zp])
    solid = _union_all([body - cut, _union_all(pieces[m - 1 :])])
    return Assembly([Part("klein bottle", solid, 1, 1)], name="klein-bottle")


# ------------------------------------------------------------------ turbocompressor
def _sweep_rod(pieces: Sequence[tuple[Any, Any, float]], radius: float, n: int, ds: float) -> Manifold:
    """A solid round rod of `radius` along a tangent-continuous path in the xz plane, as one mesh.

    The path must not come back on itself (no self-intersection is resolved).
    """
    Q, TQ, _ = _samples(pieces, ds)
    ang = 2 * np.pi * np.arange(n) / n
    e2 = np.array([0.0, 1.0, 0.0])
    C3 = np.c_[Q[:, 0], np.zeros(len(Q)), Q[:, 1]]
    T3 = np.c_[TQ[:, 0], np.zeros(len(Q)), TQ[:, 1]]
    E1 = np.cross(e2, T3)
    k = len(Q)
    rings = C3[:, None, :] + radius * (np.cos(ang)[None, :, None] * E1[:, None, :] + np.sin(ang)[None, :, None] * e2)
    pts = np.concatenate([rings.reshape(-1, 3), C3[[0, -1]]])
    bands = np.concatenate([_band(i * n, (i + 1) * n, n, False) for i in range(k - 1)])
    j = np.arange(n)
    caps = np.concatenate(
        [
            np.stack([np.full(n, k * n), (j + 1) % n, j], 1),
            np.stack([np.full(n, k * n + 1), (k - 1) * n + j, (k - 1) * n + (j + 1) % n], 1),
        ]
    )
    tris = np.concatenate([bands, caps]).astype(np.int64)
    if enclosed_volume(pts, tris) < 0:
        tris = tris[:, ::-1]
    return _manifold(pts, tris)


def _bladed_wheel(
    hub: FloatArray,
    n_blades: int,
    r0: float,
    r1: float,
    z0: float,
    z1: float,
    thickness: float,
    tip: FloatArray,
    n_seg: int,
    twist: float,
) -> Manifold:
    """A hub (revolved `hub` profile, (k, 2) in r, z) with `n_blades` thin radial blades.

    Each blade is a plate ``[r0, r1] x thickness x [z0, z1]`` trimmed by the revolved
    `tip` envelope and turned by `twist` degrees about its radial axis.
    """
    hub_solid = Manifold.revolve(CrossSection([hub]), n_seg)
    env = Manifold.revolve(CrossSection([tip]), n_seg)
    plate = Manifold.cube([r1 - r0, thickness, z1 - z0]).translate([r0, -thickness / 2, 0.0])
    plate = plate.translate([0.0, 0.0, -(z1 - z0) / 2]).rotate([twist, 0.0, 0.0]).translate([0.0, 0.0, (z0 + z1) / 2])
    blade = plate ^ env
    blades = [blade.rotate([0.0, 0.0, 360.0 * k / n_blades]) for k in range(n_blades)]
    return Manifold.batch_boolean([hub_solid, *blades], _union_op())


@register_model("turbocompressor")
def turbocompressor(
    n_compressor_blades: int = 12,
    n_turbine_blades: int = 16,
    blade_thickness: float = 0.08,
    shaft_radius: float = 0.3,
    chamber_radii: tuple[float, float] = (0.8, 2.2),
    pipe_radius: float = 0.28,
    n_seg: int = 48,
) -> Assembly:
    """A small gas-turbine-like device: compressor, combustion chamber, turbine, manifolds.

    Along the z axis: a compressor wheel (hub and twisted blades) in a casing
    ring, a shaft whose end faces sit on both wheel hubs, an annular combustion
    chamber around the shaft, and a turbine wheel; an inlet manifold pipe runs
    from the casing to the chamber and an outlet manifold from the chamber to
    the turbine.  The pipes are cut by the parts they enter (``resolve="csg"``),
    so they share an interface with them.  7 parts, as the paper's 7 colour
    markers; marker = region attribute = position in the list.
    """
    n = n_seg
    ri, ro = chamber_radii
    # compressor wheel: hub from z = -1 (nose) to 0 (back face on the shaft)
    hub_c = np.array(
        [[0.0, -1.0], [0.45, -1.0], [0.6, -0.7], [0.85, -0.45], [1.2, -0.25], [1.6, -0.12], [1.6, 0.0], [0.0, 0.0]]
    )
    tip_c = np.array([[0.0, -1.2], [0.9, -1.2], [1.5, -0.7], [1.8, -0.3], [1.8, 0.05], [0.0, 0.05]])
    wheel_c = _bladed_wheel(hub_c, n_compressor_blades, 0.2, 1.78, -1.0, -0.05, blade_thickness, tip_c, n, 25.0)
    casing_prof = _rounded_rect(2.0, -1.3, 2.6, 0.3, 0.15, 3)
    casing = Manifold.revolve(CrossSection([casing_prof]), n)
    shaft = Manifold.cylinder(4.0, shaft_radius, shaft_radius, n // 2)
    chamber_prof = _rounded_rect(ri, 1.0, ro, 3.0, 0.3, 4)
    chamber = Manifold.revolve(CrossSection([chamber_prof]), n)
    # the rim is 0.25 high: the twisted blades' lower edges (z 4.05-4.09) cross its side
    # well inside, and their faces meet the cone away from the rim's edge.  With a 0.15
    # rim, TetGen's finest mesh had zero-volume tets and 0.7-degree boundary triangles
    # where the blade faces met the cone just above the edge
    hub_t = np.array([[0.0, 4.0], [1.3, 4.0], [1.3, 4.25], [0.9, 4.45], [0.5, 4.8], [0.0, 4.8]])
    tip_t = np.array([[0.0, 3.95], [1.55, 3.95], [1.55, 4.5], [1.0, 4.85], [0.0, 4.85]])
    wheel_t = _bladed_wheel(hub_t, n_turbine_blades, 0.2, 1.55, 4.02, 4.8, blade_thickness, tip_t, n, -30.0)
    ds = 0.15
    inlet = _sweep_rod(
        [
            _line((2.3, -0.5), (3.0, -0.5)),
            _arc((3.0, 0.1), 0.6, -np.pi / 2, 0.0),
            _line((3.6, 0.1), (3.6, 1.4)),
            _arc((3.0, 1.4), 0.6, 0.0, np.pi / 2),
            _line((3.0, 2.0), (1.9, 2.0)),
        ],
        pipe_radius,
        16,
        ds,
    ).rotate([0.0, 0.0, 90.0])
    outlet = _sweep_rod(
        [
            _line((1.5, 2.7), (1.5, 3.3)),
            _arc((2.1, 3.3), 0.6, np.pi, np.pi / 2),
            _line((2.1, 3.9), (2.3, 3.9)),
            _arc((2.3, 4.5), 0.6, -np.pi / 2, 0.0),
            _line((2.9, 4.5), (2.9, 5.0)),
        ],
        pipe_radius,
        16,
        ds,
    ).rotate([0.0, 0.0, -90.0])
    parts = [
        Part("casing", casing, 1, 1),
        Part("compressor wheel", wheel_c, 2, 2),
        Part("shaft", shaft, 3, 3),
        Part("combustion chamber", chamber, 4, 4),
        Part("turbine wheel", wheel_t, 5, 5),
        Part("inlet manifold", inlet, 6, 6),
        Part("outlet manifold", outlet, 7, 7),
    ]
    return Assembly(parts, name="turbocompressor", resolve="csg")

"""manifold3d across its 3.x and 4.x releases: the one place that knows the difference.

manifold3d 4.0 removed ``FillRule``: ``CrossSection(contours, FillRule.EvenOdd)`` became
``CrossSection.even_odd(contours)``, and ``CrossSection.offset`` takes the number of
segments of a round corner as ``quality`` instead of ``circular_segments``. Both fill rules read the contours by the even-odd rule (a point
is inside when it is inside an odd number of them), so a contour list with holes means
the same whatever the orientation of each contour.
"""

from __future__ import annotations

from collections.abc import Sequence

from manifold3d import CrossSection

from ._typing import FloatArray

_V4 = hasattr(CrossSection, "even_odd")


def even_odd(contours: Sequence[FloatArray]) -> CrossSection:
    """Cross-section of `contours` ((k, 2) float64 each) read by the even-odd rule."""
    if _V4:
        return CrossSection.even_odd(list(contours))
    from manifold3d import FillRule  # manifold3d 3.x

    return CrossSection(list(contours), FillRule.EvenOdd)


def offset(cs: CrossSection, delta: float, segments: int) -> CrossSection:
    """`cs` grown by `delta` (shrunk where negative), round corners of `segments` per turn."""
    if _V4:
        return cs.offset(delta, quality=segments)
    return cs.offset(delta, circular_segments=segments)

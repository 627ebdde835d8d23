"""The kernel layer: small vectorized geometry functions that every stage calls.

Each predicate has one home here; the modules import numpy (scipy's KD-tree and
sparse graphs inside the functions that need them) and nothing of tetpipe above
``_typing`` and ``errors``.

- :mod:`.arrays`: row membership, histogram counts, id lists in messages, ranges.
- :mod:`.polygons`: CSR polygon cycles, Newell normals, plane bases, 2-D
  point-in-polygon, ear clipping.
- :mod:`.tets`: the tet's local faces and edges.
- :mod:`.shells`: splitting a triangle surface into shells, solid angles and
  generalized winding numbers.
- :mod:`.locate`: closest point on triangles, the exact nearest-triangle locator,
  ray-triangle tests, point-inside-solid and seed points.
"""

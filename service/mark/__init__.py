"""Paper A: range between aircraft and runway from a circular mark seen by an onboard camera.

- `equations`: the paper's equations (1)-(18), exactly as printed.
- `measure`: find the luminous mark in an image and fit its ellipse (the paper's x, y extents).
- `exact`: beyond the paper, the exact solution from the full camera model.
- `render`: synthetic views of a mark for tests and benchmarks.
- `landing_target`: pure MAVLink LANDING_TARGET encoding of a result.
- `api`: the station's `POST /api/mark-range` route (an adapter: it reads request bodies).

The pure modules never open files or sockets and never read the clock.
"""

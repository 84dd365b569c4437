# Quality metrics (stages/metrics.py); all of them are computed on every run.
enabled: true
self_intersections: true   # count intersecting triangle pairs that involve a new face (Open3D)

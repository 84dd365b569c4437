# Quality metrics (stages/metrics.py); all of them are computed on every run.
enabled: true
self_intersections: true   # count intersecting triangle pairs that involve a new face or one smoothing moved (Open3D; on bunny_zipper smoothed whole: 2.2 s of a 21 s run)
distance_to_input: true    # Hausdorff and RMS distances between the cleaned input and the output (Open3D raycasting)

# Chart strategy (stages/charts.py): auto | global | per_hole
strategy: per_hole
ring_width_edges: 3               # per_hole: face rings around a hole (a count of edges; 3, 5 and 8 as accurate, 3 the most conformal and the cheapest: benchmarks/charts_accuracy.md)
min_ring_width_edges: 1           # shrink down to this width when the ring is not a disc with holes
max_ring_width_edges: 6           # ... then grow up to this width
retry_per_hole: true              # retry a hole that fails in its chart in a smaller per-hole chart
global_max_faces: 0                # auto: a disc-with-holes component up to this many faces (a count) gets one global chart; 0: none (the default: per-hole charts were as accurate on the open scans and 2-4x faster, benchmarks/charts_accuracy.md)
report_atlas: false               # also cut the whole mesh with the automatic atlas (dde/atlas.py) and report it: charts, distortion per chart, seam length, time
atlas_chart_faces: 20000          # atlas: target faces per chart (a count)
max_conformal_distortion: 4.0     # atlas: a chart whose LSCM has a p95 sigma_max/sigma_min above this is split

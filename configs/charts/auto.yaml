# Chart strategy (stages/charts.py): auto | global | per_hole
strategy: auto
ring_width_edges: 3               # per_hole: face rings around a hole (a count of edges)
min_ring_width_edges: 1           # shrink down to this width when the ring is not a disc with holes
max_ring_width_edges: 6           # ... then grow up to this width
retry_per_hole: true              # retry a hole that fails in its chart in a smaller per-hole chart
global_max_faces: 20000           # auto: a disc-with-holes component up to this many faces (a count) gets one global chart
report_atlas: false               # also cut the whole mesh with the automatic atlas (dde/atlas.py) and report it: charts, distortion per chart, seam length, time
atlas_chart_faces: 20000          # atlas: target faces per chart (a count)
max_conformal_distortion: 4.0     # atlas: a chart whose LSCM has a p95 sigma_max/sigma_min above this is split

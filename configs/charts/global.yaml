# Chart strategy (stages/charts.py): auto | global | per_hole
strategy: global
ring_width_edges: 3               # per_hole: face rings around a hole (a count of edges)
min_ring_width_edges: 1           # shrink down to this width when the ring is not a disc with holes
max_ring_width_edges: 6           # ... then grow up to this width
retry_per_hole: true              # retry a hole that fails in its chart in a smaller per-hole chart
global_max_faces: 20000           # auto: a disc-with-holes component up to this many faces (a count) gets one global chart

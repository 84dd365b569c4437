# Which boundary loops are holes to fill (stages/holes.py); the others stay open as borders.
fill_all: false                   # true: every loop is a hole
max_hole_edges: 2000              # loops with more edges (a count) are borders
max_hole_perimeter_rel_diag: 2.0  # loops longer than this, relative to the bbox diagonal, are borders
longest_loop_is_border: auto      # auto | true | false, per edge-connected component
border_isoperimetric_min: 0.1     # auto: the longest loop is a border when L^2/(4 pi A_component) >= this
tube_end_max_alignment: 0.4     # loops where the surrounding faces align with the loop normal less than this (0..1) are tube ends: borders (0: off)
tube_end_max_coherence: 0.3     # ... and whose faces' mean unit normal is shorter than this (0..1: the walls of a tube face all around it; 1: alignment alone)

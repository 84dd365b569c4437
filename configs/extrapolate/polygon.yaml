# Border extrapolation (stages/extrapolate.py, dde/extrapolate.py; Lévy 2003 §1.2, Figure 1):
# continue the surface beyond its borders along the minimal-energy surface.
mode: polygon                # none | offset: move each border outward by a 3D distance | polygon: to a drawn outline
borders: longest             # all | longest (per component) | [ids]: loop ids from `loops` in report.json (borders only)
distance_rel_diag: 0.05      # the extension's width in 3D, relative to the bounding-box diagonal
distance_mean_edges: null    # ... or in mean edge lengths (set one of the two, the other null)
polygon_file: ???            # polygon mode: JSON {"uv": [[u, v], ...], "border": id} or CSV u,v in the chart's parameter space
export_charts: false         # write charts/border_<id>.json + .png (the chart's parameter space, to draw polygons in)
chart_rings: 6               # the chart around a border: this many face rings (a count of edges) ...
min_chart_rings: 2           # ... shrunk down to this when it is not a disc with holes ...
max_chart_rings: 10          # ... then grown up to this
area_scale: 1.0              # max new-triangle area = area_scale x the mean uv area of the faces along the border
local_rings: 3               # face rings along the border for that mean (a count)
min_angle_deg: 20.0          # Triangle's minimum-angle bound, degrees
max_new_vertices: 200000     # resource guard per border (a count of vertices)
spacing_scale: 1.0           # new-border vertex spacing = this x the median uv length of the old border's edges
smooth_iterations: 10        # Taubin passes on the offset curve (a count; 0: none)
margin_rel_spacing: 0.3      # the new border keeps at least this far from the old one, relative to the spacing
initial_guess: poisson       # poisson: positions whose gradient follows the border's Jacobians extended harmonically | shepard: blend of pointwise first-order predictions
extrapolation_neighbours: 8  # shepard: border vertices blended (a count)
side: auto                   # where the surface continues: auto (from the border's geodesic turning) | outer: beyond a scan's edge | inner: into a hole rim
calibration_iterations: 2    # offset: rounds that rescale the offset so the initial guess's 3D width is the distance (a count)
skinny_max_rounds: 4         # paper step 6 on the band: rounds of inserting vertices where new triangles are large in 3D (a count; 0: off)
skinny_round_iterations: 5   # SQP iterations after each round (a count)
warm_start_sqp_iterations: 3  # SQP iterations before Newton/BFGS in the band's minimizations (a count): a band starts far from the minimum
bite_max_rings: 3            # offset: a chart whose border LSCM folds over (a spike of a ragged border) has its defects bitten out, up to this many face rings around them (a count; 0: off); the faces go, the band rebuilds the surface there
bite_max_fraction: 0.02      # ... removing at most this fraction of the chart's faces
min_new_angle_deg: 0.5       # guard: an extension whose new 3D triangles have a smaller angle (degrees) fails
reject_crossings: true       # guard: an extension whose new triangles cross the surface (the kept chart, the rest of the mesh, the bands so far, each other) fails its attempt, so the next chart width is tried, else the border is left as it is (false: keep it; metrics.self_intersections counts it)
time_budget_s: null          # resource guard: borders, and chart widths of the border in progress, not started within this many seconds of the stage are reported, not attempted (null: none)

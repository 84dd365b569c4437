# Surface blending (stages/blend.py, dde/blend.py; Lévy 2003 §1.2 "surface blending", Figure 6):
# join scan fragments separated by thin gaps with one minimal-energy surface; old vertices never move.
mode: none                   # none | auto: join the fragments that lie within max_gap | manual: the fragments and 2D similarities of placement_file
max_gap_rel_diag: 0.03       # fragments whose borders come this close are joined, relative to the bounding-box diagonal
max_gap_mean_edges: null     # ... or in mean edge lengths (set one of the two, the other null)
placement_file: null         # manual: JSON {"fragments": [{"component": c, "scale": s, "rotation_deg": a, "translation": [u, v]}, ...]} (blend/placement_<i>.json of an auto run has this form)
min_fragment_faces: 20       # auto: components with fewer faces (a count) are not joined
export_placement: true       # write blend/placement_<i>.json: each fragment's own uv map and the similarity that placed it
closing_scale: 0.75          # gaps narrower than 2 x closing_scale x max_gap (in the common parameter space) are closed
gap_weight_scale: 2.0        # auto placement: vertex weights exp(-d / (gap_weight_scale x max_gap)), d the 3D distance to the other fragments
area_scale: 1.0              # max new-triangle area = area_scale x the mean uv area of the fragments' faces along the gap
local_rings: 3               # face rings along the gap for that mean (a count)
min_angle_deg: 20.0          # Triangle's minimum-angle bound, degrees
max_new_vertices: 200000     # resource guard per blend (a count of vertices)
spacing_scale: 1.0           # vertex spacing of the outline across a gap = this x the median uv edge of the fragments' borders
margin_rel_spacing: 0.3      # closing-curve points nearer a fragment than this x the spacing are dropped
min_new_angle_deg: 0.5       # guard: a blend whose new 3D triangles have a smaller angle (degrees) fails
time_budget_s: null           # seconds: no blend is started after it, and the minimizations stop there (null: none)

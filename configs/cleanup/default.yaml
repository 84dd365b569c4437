# Open3D mesh cleanup (stages/cleanup.py). Each step's counts go to report.json.
merge_distance_rel_diag: 0.0      # merge vertices closer than this, relative to the bbox diagonal (0: exact duplicates only)
remove_duplicated_vertices: true # merge vertices at exactly one position when on a border or unused (seams, STL soups); two closed fans that touch stay apart
remove_degenerate_triangles: true
remove_duplicated_triangles: true # also faces repeating the same three vertices in another order
remove_non_manifold_edges: true   # Open3D drops the smallest faces at edges with 3+ faces
orient: true                      # orient faces consistently; drop the smaller face at non-orientable folds
max_orient_rounds: 10             # count of orient/drop rounds
min_component_faces: 10           # remove edge-connected components with fewer faces (a count)
min_component_area_rel: 0.0       # ... or with less than this fraction of the total area

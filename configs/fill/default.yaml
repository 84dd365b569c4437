# Triangulating holes in parameter space (dde/triangulate.py, paper steps 3-4)
area_reference: local   # local: mean parameter-space area of the faces within local_rings of the hole; chart: of the whole chart
local_rings: 3          # a count of face rings, for area_reference=local
area_scale: 1.0         # max new-triangle area = area_scale x the reference mean area (paper: 1)
min_angle_deg: 20.0     # Triangle's minimum-angle bound in degrees (0: none)
max_new_vertices: 200000  # resource guard: holes needing more new vertices (a count) are skipped
projection_fallback: true  # retry a hole whose chart LSCM fails on a planar projection of its ring
min_new_angle_deg: 0.5     # guard: a hole whose optimized new triangles have a smaller angle (degrees) is reported as failed
max_fold_deg: 120.0        # guard: normals of two adjacent faces at a new face more than this apart (degrees) are a fold (flipped triangles): retried with SQP, then the next parameterization, then reported (null: off)
accept_forced_folds: true  # a folded fill is accepted when the outline itself forces the fold (its best triangulation without new vertices folds past max_fold_deg: a fin of the scan at the rim) and the fill crosses nothing (reject_crossings' test)
reject_crossings: true     # guard: a fill whose new triangles cross the surface (its chart, the rest of the mesh, other fills, each other: a thin wall or a leg next to the hole) fails its attempt, and the next parameterization, then the last resorts are tried (as MeshLab's close-holes 'prevent self-intersections'); false: keep such fills (report.json still counts them under metrics.self_intersections)
max_dihedral_loop: 300     # the min-dihedral triangulation of an outline (forced folds, last fallbacks) runs on outlines up to this many edges (a count; its cost is cubic: ~1 s at 275)
last_resort: dihedral_patch  # when every parameterization fails: dihedral_patch (close the hole with the outline's min-dihedral triangulation, no new vertex, unless it crosses the surface or reuses an edge; else with a fan around one new vertex at the outline's centroid, unless that crosses the surface; reported) | none (leave it open)
last_resort_min_angle_deg: 0.05  # guard of the last resorts (degrees): a patch or fan with a smaller angle is refused; lower than min_new_angle_deg, since a sliver hole (nearly collinear outline vertices) can only be closed by a sliver triangle
initial_guess: biharmonic  # start of the MES minimization (step 5): biharmonic (minimizes the thin-plate energy in parameter space over the new faces and the old ones along the hole, so it leaves the rim tangentially; chosen by scripts/bench_chart_choice.py: RMS to the ground truth x0.95 on the 96 cut holes, x0.97 on 79 of meshes outside ../shared, lower MES minima) | harmonic (in parameter space over the new faces: C0 at the rim)
skinny_max_rounds: 4       # paper step 6: rounds of inserting vertices where new triangles are large in 3D (a count; 0: off)
skinny_score: area         # area: A_3D / target area (decreases under refinement) | ratio: the paper's literal A_3D / A_uv
skinny_round_iterations: 0 # SQP iterations after each step-6 round (a count; 0: only the paper's "re-optimize afterwards", one full minimization of the final mesh; 5 is 30 % slower and no more accurate)
inner_fairness: true       # paper §2.4: smooth the hole's triangulation in parameter space, slide the new vertices along the surface to it, re-minimize MES (chosen by measurement: RMS to the ground truth x0.963 on the 96 cut holes, x0.966 on 79 of meshes outside ../shared (benchmarks/inner_fairness, benchmarks/external/inner_fairness); small fills take up to 2x the time; mesh independence 0.128 -> 0.0996 % on the bust's 5 % cut: benchmarks/mesh_independence.md) | false: skip it
inner_fairness_iterations: 50  # damped umbrella-smoothing iterations in parameter space (a count; null: move straight toward their limit, the uniform harmonic map, with the same guards)
time_budget_s: null         # resource guard: holes not started within this many seconds of the dde stage are reported, not attempted (null: none)

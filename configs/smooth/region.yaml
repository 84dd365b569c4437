# DDE as a low-pass filter (stages/smooth.py, dde/smooth.py; Lévy 2003 §1.2, Figure 2): the free
# vertices minimize the MES energy for the kept parameterization plus a pull toward their input positions.
mode: region                 # none | region
region: all                  # all | indices | sphere | box | rings | noise (which vertices are free)
indices_file: null           # indices: vertex ids of the input file (text, JSON list or .npy)
centre: null                 # sphere: [x, y, z], model units
radius_rel_diag: 0.1         # sphere: radius relative to the bounding-box diagonal
box_min: null                # box: [x, y, z], model units
box_max: null                # box: [x, y, z], model units
vertices: null               # rings: [ids] of the input file
rings: 3                     # rings: the region is within this many rings of the vertices (a count of edges)
k_sigma: 2.0                 # noise: free the vertices farther than k_sigma x the robust noise level from their local plane
noise_rings: 2               # noise: the local plane fits this many rings (a count)
noise_dilate: 1              # noise: grow the noisy vertices by this many rings (a count)
falloff_rings: 2             # rings around the region freed with a growing pull, so the zone blends in (a count)
attachment: 0.3              # strength of the pull toward the input, dimensionless: weight = attachment / mean edge length^2 (lower: smoother, flatter; 0: pure MES)
dof: normal                  # normal: vertices move along the input's smoothed normals (no tangential slide) | xyz (the paper)
normal_rings: 2              # rings over which those normals are averaged (a count)
warm_start_sqp_iterations: 10  # SQP iterations before Newton/BFGS (a count): from a noisy start Newton's Hessian is indefinite
guard_min_angle_deg: 2.0     # a face whose smallest angle falls below this (degrees, and below half its input's) stiffens its vertices ...
guard_rounds: 4              # ... and its patch is solved again, at most this many times (a count)
guard_crossings: true        # a face that comes to cross another (one sheet of a thin part through another) is guarded the same way
parameterization: auto       # auto: the input's texture coordinates when the patch has them without a seam, else LSCM | lscm | texture | unfold: each edge on the isometric unfolding of its two input triangles, no atlas (patching=joint only)
reparameterize: 1            # lscm: recompute LSCM on the smoothed patch and smooth again from the input, this many times (a count)
support_rings: 2             # fixed rings around the free vertices in each patch (a count)
max_patch_faces: 200000      # split larger patches (a count of faces)
patching: joint              # joint: one solve over the zone cut by the atlas, MES continuous across seams | split / atlas: patches solved in turn (sweeps)
atlas_chart_faces: 20000     # atlas: target faces per chart (a count)
sweeps: 2                    # passes over the patches when the zone needs several (a count)
time_budget_s: null          # resource guard: the minimizations stop at this many seconds after the stage starts (stop_reason time_budget, the last accepted step kept); patches not started are reported (null: none)

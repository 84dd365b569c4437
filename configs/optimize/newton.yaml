# MES minimization (dde/optimize.py, paper step 5, §2.3) with Newton's method
method: newton            # newton: exact analytic Hessian of the free variables, per-edge PSD projection + Levenberg-Marquardt damping as the fallback, Armijo backtracking
weighting: consistent    # consistent: 3|e|^2/(4(A(T)+A(T'))), mesh-independent (benchmarks/mesh_independence.md) | paper: 1/(A(T)+A(T')) exactly as §2.3
sqp_first_norms: current  # SQP only, unused by newton (current: norms frozen at the initial guess | one: the paper's 1 at iteration 0)
rel_decrease: 1.0e-6      # stop when an accepted step lowers F by less than this fraction (dimensionless)
rel_gradient: 1.0e-8      # ... or when |grad F| over the free vertices falls below this fraction of its initial value (dimensionless)
max_iterations: 50        # ... or after this many Newton iterations (a count; a hole fill from the harmonic guess takes about 6)
backend: cholespy         # sparse factorization: cholespy (default, a wheel) | superlu | cholmod (extra) | cvxopt (extra, GPL-3; 1.3-1.6x faster fills of holes over 10k new vertices) | auto (fastest installed: not reproducible across machines)
warm_start_sqp_iterations: 0   # newton/bfgs: SQP iterations run first (a count, included in the iteration total); 0: on the 96 cut holes of bench_chart_choice.py, 2 reached the same fills (RMS ratio 1.000, 96/96 valid) in more time, now that a factorization is cheap (PatternCholesky) and an indefinite first Hessian takes Newton's PSD fallback; with dof=xyz, 10 avoids a collapsed-triangle basin
dof: normal               # normal: each new vertex moves along the normal of the initial surface (1 variable) | xyz: free in 3D, as in the paper (can collapse triangles)
reuse_factorization: true # newton/sqp: solve later systems by conjugate gradients preconditioned with the last factorization (same steps to the solve tolerance) | false: factorize every system
bfgs_preconditioner: sqp  # bfgs only: sqp: L-BFGS preconditioned by 2Q_ff at the initial guess | none: scipy L-BFGS-B unpreconditioned (thousands of iterations on large holes)
max_memory_gb: auto       # resource guard: a sparse factorization whose memory estimate is above this (GB; auto: 80% of the physical memory; null: none) is refused with a ResourceError

# MES minimization (dde/optimize.py, paper step 5, §2.3) with Newton's method
method: newton            # newton: exact analytic Hessian of the free vertices (3k×3k), per-edge PSD projection + Levenberg-Marquardt damping as the fallback, Armijo backtracking
weighting: paper          # paper: 1/(A(T)+A(T')) exactly as §2.3 | consistent: 3|e|^2/(4(A(T)+A(T')))
sqp_first_norms: current  # SQP only, unused by newton (current: norms frozen at the initial guess | one: the paper's 1 at iteration 0)
rel_decrease: 1.0e-6      # stop when an accepted step lowers F by less than this fraction (dimensionless)
rel_gradient: 1.0e-8      # ... or when |grad F| over the free vertices falls below this fraction of its initial value (dimensionless)
max_iterations: 50        # ... or after this many Newton iterations (a count; a hole fill from the harmonic guess takes about 6)
backend: cholespy         # sparse factorization: cholespy (default, a wheel) | superlu | cholmod (extra) | auto (fastest installed: not reproducible across machines)
warm_start_sqp_iterations: 10  # newton/bfgs: run this many SQP iterations first (a count); 0: start from the harmonic guess

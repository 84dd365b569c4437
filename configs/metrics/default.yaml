# Quality metrics (stages/metrics.py); all of them are computed on every run.
enabled: true

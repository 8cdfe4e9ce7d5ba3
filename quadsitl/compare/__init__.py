"""`quadsitl compare`: the paper's PID and the geometric controller flown on identical conditions
(study.py: the cases; metrics.py: what is measured; report.py: comparison.json, comparison.png and
the Markdown report; montecarlo.py: the paper's scenario over Table 2's uncertainties)."""

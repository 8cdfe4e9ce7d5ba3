"""Monte-Carlo robustness: a scenario flown over sampled parameters (Table 2's, or any a study file
names).

`study` says what is flown and sampled (`paper_study`, or a study file), `sampling` draws the
parameters reproducibly (the same seed gives the same sample i however the samples are split into
chunks), `batch` flies one chunk as one compiled batch through the scenario's timeline and reduces
each vehicle's response to its Table 4 metrics on the fly, `summary` turns the per-vehicle metrics
into percentiles, worst cases and a histogram, and `cli` is `quadsitl montecarlo`.
"""

from quadsitl.montecarlo.batch import CHANNELS, METRICS, fly_chunk, run_chunk
from quadsitl.montecarlo.sampling import UNCERTAIN, draw
from quadsitl.montecarlo.study import Study, load, paper_study

__all__ = ["CHANNELS", "METRICS", "UNCERTAIN", "Study", "draw", "fly_chunk", "load", "paper_study",
           "run_chunk"]

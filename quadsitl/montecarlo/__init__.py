"""Monte-Carlo robustness of the paper's controller over the plant uncertainties of Table 2.

`sampling` draws the uncertain parameters reproducibly (the same seed gives the same sample i however
the samples are split into chunks), `batch` flies one chunk as one compiled batch and reduces each
vehicle's response to its Table 4 metrics on the fly, `summary` turns the per-vehicle metrics into
percentiles, worst cases and a histogram, and `cli` is `quadsitl montecarlo`.
"""

from quadsitl.montecarlo.batch import METRICS, CHANNELS, run_chunk
from quadsitl.montecarlo.sampling import UNCERTAIN, draw

__all__ = ["CHANNELS", "METRICS", "UNCERTAIN", "draw", "run_chunk"]

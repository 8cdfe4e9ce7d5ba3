"""The bench suite behind `bin/bench`: quadsitl's figures and the baselines they are compared with."""

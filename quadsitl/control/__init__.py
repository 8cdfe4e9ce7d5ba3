"""Controllers: from the estimated state and the references to thrust and moments."""

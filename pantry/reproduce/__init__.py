"""pantry.reproduce: the paper's whole protocol in one call."""

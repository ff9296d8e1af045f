"""Methods we compare against: a classical symmetry detector and the outlier filters users try first."""

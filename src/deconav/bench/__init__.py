"""Speed measurements behind ``deconav bench``: medians of repeated runs, peers in the same run."""

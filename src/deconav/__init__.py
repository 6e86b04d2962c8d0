"""deconav: train and benchmark path planners for interior-decoration robots."""

__version__ = "0.1.0"

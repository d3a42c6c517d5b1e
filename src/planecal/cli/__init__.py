"""Command-line interface (``planecal``)."""

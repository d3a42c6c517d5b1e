"""File formats: importers, exporters and result loading (above the solvers)."""

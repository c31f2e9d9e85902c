"""Sweeps: a YAML spec, its grid, and the chunked runner that fills an HDF5 stability map."""

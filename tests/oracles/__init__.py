"""Independent numerical oracles (numpy/scipy/mpmath only; no casgear imports). See README.md."""

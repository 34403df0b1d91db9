"""Low-level helpers every stage may use: shared defaults, checksums, the trust rules for code references, plot
styling, Ray jobs. Imports nothing else from the package."""

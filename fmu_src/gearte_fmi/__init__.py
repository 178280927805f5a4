"""gearte_fmi: thin FMI plumbing shared by the gearte pythonfmu slaves (bundled in each FMU)."""

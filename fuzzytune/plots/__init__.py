"""Matplotlib figures (Agg backend): MFs, control surfaces, rule grids, sweeps."""

"""Trainers of the RNR-Map networks (``python -m rnr_viz.train <name>``)."""

"""Figures: Figure 6 panels, per-manoeuvre grids, loss curves, error by waypoint (``tridentnet visualize``)."""

"""Evaluation: the paper's metrics, baselines, robustness and the report (``tridentnet evaluate``)."""

"""Closed-loop driving: planners drive a simulated vehicle through a world's episodes, scored as nuPlan scores.

``vehicle`` (kinematic bicycle with actuator lags), ``speed_profile`` (speeds for spatial waypoints),
``controllers`` (pure pursuit), ``planners`` (TridentNet, its plan refined on the drivable area, best-of-modes
and the baselines), ``metrics`` (pure numpy), ``harness`` (episodes), ``figures`` (GIFs, summary PNGs) and ``cli``
(``tridentnet drive``). Only the model planners import torch. See ``docs/closed-loop.md``.
"""

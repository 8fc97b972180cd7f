"""The local scene from sensors: calibration, a simulated LiDAR and camera, segmenters and the mapping pipeline.

Frames (metres, right-handed):

- **vehicle**: x forward, y left, z up, origin on the ground under the rear axle (the drive logs' pose; AV2's
  ``egovehicle`` frame has the same axes).
- **lidar**: x forward, y left, z up at the LiDAR's optical centre; ``vehicle_from_lidar`` places it.
- **camera** (optical, OpenCV): x right, y down, z along the optical axis; ``vehicle_from_camera`` places it.
- **world**: the world's local frame (x east, y north, z up, ground at z = 0 in synthetic worlds).

``tridentnet map build`` (``sensors.cli``) runs :mod:`tridentnet.sensors.build` over a world's drives. numpy and
OpenCV only; torch is imported only by :class:`tridentnet.sensors.segmenter.TorchSegmenter`.
"""

"""On the vehicle: ONNX export and onnxruntime inference (``onnx_export``, ``onnx_runtime``), ROS bags in and out
(``rosbag_io``, ``plan_bag``), and their CLI (``tridentnet export onnx``, ``tridentnet plan-bag``). See
docs/deployment.md. Needs the ``deploy`` extra (``pip install tridentnet[deploy]``)."""

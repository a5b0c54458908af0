"""rosbag2 (MCAP) bags without rosbag2: ``bite-transfer bag record | play | info``.

* :mod:`.bagfile` (no rclpy): the typestore (``Stores.ROS2_JAZZY`` plus the workspace's
  messages), writing (:class:`~.bagfile.BagWriter`), opening and validating
  (:func:`~.bagfile.open_bag`), reading decoded messages (:func:`~.bagfile.read_messages`),
  the QoS choices of record and play, ``--max-rate`` throttling, the errors.
* :mod:`.recorder` (rclpy): :class:`~.recorder.Recorder`, raw (CDR) subscriptions written as
  they arrive.
* :mod:`.player` (rclpy): :class:`~.player.Player`, raw publications with the bag's timing and
  the recorded publishers' offered QoS.

The bags are standard rosbag2 version 9 MCAP bags (``ros2 bag info/play`` read them).
"""

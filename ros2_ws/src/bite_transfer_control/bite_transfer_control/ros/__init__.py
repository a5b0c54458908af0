"""ROS conversions and publishers of the control nodes."""

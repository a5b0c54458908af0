"""ROS-side helpers shared by every package's nodes (the only part of core that imports ROS)."""

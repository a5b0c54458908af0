"""rclpy nodes of bite_transfer_planner (thin shells over the library modules)."""

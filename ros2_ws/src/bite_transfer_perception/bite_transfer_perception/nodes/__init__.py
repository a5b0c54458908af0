"""rclpy nodes of bite_transfer_perception (thin shells over the library modules)."""

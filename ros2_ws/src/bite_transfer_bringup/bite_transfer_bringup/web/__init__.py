"""The web app's library: the commands it accepts, the page state, the server and the page (no rclpy)."""

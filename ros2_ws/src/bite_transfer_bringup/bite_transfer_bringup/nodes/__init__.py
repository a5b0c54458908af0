"""The bringup package's nodes (the web app)."""

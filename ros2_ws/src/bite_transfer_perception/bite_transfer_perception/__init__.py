"""bite_transfer_perception: see the package README."""

"""bite_transfer_control: see the package README."""

"""The control package's nodes (thin shells over the library)."""

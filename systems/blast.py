"""blast effect (to be written)."""

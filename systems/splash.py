"""splash effect (to be written)."""

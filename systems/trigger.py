"""trigger effect (to be written)."""

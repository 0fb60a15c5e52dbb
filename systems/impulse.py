"""impulse effect (to be written)."""

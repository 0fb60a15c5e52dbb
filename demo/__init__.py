"""Flot's demo programs: ``python -m demo`` (the pygame demo) and ``python -m demo.bench``."""

"""``python -m demo``: until the pygame front end lands, runs the benchmark (demo.bench)."""
from demo.bench import main

main()

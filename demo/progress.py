"""A one-line terminal progress bar on stderr (stdout stays clean for --json output)."""
import sys
import time


class Progress:
    def __init__(self, total, label="", stream=sys.stderr, width=30):
        self.total, self.label, self.stream, self.width = max(total, 1), label, stream, width
        self.start = time.perf_counter()
        self.enabled = stream.isatty() if hasattr(stream, "isatty") else False

    def update(self, done, note=""):
        if not self.enabled:
            return
        filled = int(self.width * done / self.total)
        elapsed = time.perf_counter() - self.start
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{done}/{self.total} {elapsed:5.1f}s {note}  ")
        self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

"""Snapshots: the whole state in memory or in a versioned .npz (to be written)."""


class SnapshotError(ValueError):
    """A file or snapshot that is not a valid Flot snapshot; the message names the field."""


class Snapshot:
    pass


def take(sim):
    raise NotImplementedError


def restore(sim, snap):
    raise NotImplementedError


def save(sim, path):
    raise NotImplementedError


def load(cls, path):
    raise NotImplementedError

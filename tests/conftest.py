"""Shared test helpers: the brute-force references the engine is checked against."""
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import esper  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402


def brute_force_pairs(a, b, h):
    """{(i, j)}: every row i of a and j of b with |a_i − b_j|² < h², all pairs compared (O(n²)),
    the squared distance summed in the same order as the engine (dx² + dy² [+ dz²])."""
    d = a[:, None, :] - b[None, :, :]
    r2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    if a.shape[1] == 3:
        r2 = r2 + d[..., 2] * d[..., 2]
    i, j = np.nonzero(r2 < h * h)
    return set(zip(i.tolist(), j.tolist()))


def listed_pairs(nbrs, n):
    """{(i, j)} held by a NeighbourList for rows < n."""
    return {(i, int(j)) for i in range(n) for j in nbrs.index[i, :nbrs.count[i]]}


@pytest.fixture
def game_world(request):
    """A fresh current esper world for the test (a game's own), deleted afterwards; its name."""
    previous = esper.current_world
    name = f"game-{request.node.name}"
    esper.switch_world(name)
    yield name
    esper.switch_world(previous)
    esper.delete_world(name)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def pygame_display():
    """A tiny display, so that renderers can convert surfaces to its pixel format."""
    import pygame          # optional at import time: only the render tests need it
    pygame.display.init()
    pygame.display.set_mode((8, 8))
    yield

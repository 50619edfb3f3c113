"""Seed streams: training and evaluation randomness can never coincide.

A user-facing seed (an int) is combined with a purpose (``'train'``,
``'eval'``, ...) through :class:`numpy.random.SeedSequence`, so that
``generator(0, 'train')`` and ``generator(0, 'eval')`` draw from independent
streams whatever the two integers are.
"""
import zlib

import numpy as np

STREAMS = ('train', 'eval', 'test', 'scene', 'refine', 'init', 'robot', 'validation')


def seed_sequence(seed, stream):
    if stream not in STREAMS:
        raise ValueError(f'unknown seed stream {stream!r}; one of {", ".join(STREAMS)}')
    if int(seed) < 0:
        raise ValueError(f'seed must be >= 0, got {seed}')
    return np.random.SeedSequence([int(seed), zlib.crc32(stream.encode())])


def generator(seed, stream):
    """A numpy Generator for ``seed`` in the named ``stream``."""
    return np.random.default_rng(seed_sequence(seed, stream))


def check_random_state(random_state):
    """scikit-learn's convention: None, an int, or a Generator -> Generator."""
    if isinstance(random_state, np.random.Generator):
        return random_state
    if random_state is None or isinstance(random_state, (int, np.integer)):
        return np.random.default_rng(random_state)
    raise ValueError(f'random_state must be None, an int or a numpy Generator, got {type(random_state).__name__}')

"""Model and data files: ``.npz`` written atomically, read without pickle.

Every learned model and data set of the project goes through these two
functions, so that an interrupted run never leaves a half-written file and a
damaged or foreign file gives one clear error naming it.
"""
import contextlib
import json
import os
import tempfile
import zipfile
import zlib

import numpy as np

FORMAT_KEY = '__eyehand_format__'


class ModelFileError(RuntimeError):
    """A model or data file is missing, damaged, or of another kind."""


@contextlib.contextmanager
def atomic_write(path, mode='wb'):
    """Open a temporary file beside ``path``; it replaces ``path`` only if the block succeeds."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix='.' + os.path.basename(path) + '.', suffix='.tmp', dir=directory)
    try:
        with os.fdopen(fd, mode) as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_json(path, obj, indent=2):
    """Write ``obj`` as JSON to ``path`` atomically; return the path."""
    with atomic_write(path, 'w') as f:
        json.dump(obj, f, indent=indent)
        f.write('\n')
    return os.fspath(path)


def save_npz(path, kind, version=1, **arrays):
    """Write ``arrays`` to ``path`` atomically, tagged with ``kind`` and ``version``."""
    tag = json.dumps({'kind': kind, 'version': int(version)})
    with atomic_write(path) as f:
        np.savez_compressed(f, **{FORMAT_KEY: np.array(tag)}, **arrays)
    return os.fspath(path)


ZIP_MAGIC = b'PK\x03\x04'   # every .npz is a zip archive: its first local file header
REASON_CHARS = 80            # a library's message quoted in a reason is cut here


def _short(text, limit=REASON_CHARS):
    text = ' '.join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def load_npz(path, kind, version=1, required=(), remedy=None):
    """Read a file written by :func:`save_npz`; return a dict of arrays.

    Raises :class:`ModelFileError` with one line naming ``path`` and the
    reason when the file is missing, not an npz archive, truncated, has a
    damaged member, holds pickled objects, is of another ``kind`` or
    ``version``, or lacks one of the ``required`` arrays; ``remedy`` (the
    command that makes a good file) ends the line.
    """
    path = os.fspath(path)

    def error(reason):
        return ModelFileError(f'{path}: {reason}' + (f'; make a good one with: {remedy}' if remedy else ''))

    if not os.path.exists(path):
        raise error('no such file')
    if os.path.isdir(path):
        raise error('is a directory, not an .npz file')
    try:
        with open(path, 'rb') as f:
            head = f.read(len(ZIP_MAGIC))
    except OSError as exc:
        raise error(f'cannot be read ({_short(exc.strerror or exc)})') from None
    if not head:
        raise error('empty file, not an .npz archive')
    if head != ZIP_MAGIC:
        raise error('not an .npz archive (no zip header)')
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise error(f'truncated or damaged .npz archive ({_short(exc)})') from None
    arrays = {}
    with archive:
        for name in archive.files:
            try:
                arrays[name] = archive[name]
            except ValueError as exc:
                if 'pickle' in str(exc):
                    raise error(f'member {name!r} holds Python objects (pickled data), which are never loaded') \
                        from None
                raise error(f'damaged member {name!r} ({_short(exc)})') from None
            except Exception as exc:   # zlib.error, BadZipFile (CRC), EOFError, ...: the bytes inside are bad
                kind_of = type(exc).__name__ if type(exc).__module__ == 'builtins' else \
                    f'{type(exc).__module__}.{type(exc).__name__}'
                raise error(f'damaged member {name!r} ({kind_of}: {_short(exc)})') from None
    if FORMAT_KEY not in arrays:
        raise error(f'not an eyehand file (no format tag); expected a {kind!r} file')
    try:
        tag = json.loads(str(arrays.pop(FORMAT_KEY)))
    except ValueError:
        tag = None
    if not isinstance(tag, dict):
        raise error('damaged format tag')
    if tag.get('kind') != kind:
        raise error(f'is a {_short(repr(tag.get("kind")), 40)} file, expected {kind!r}')
    if tag.get('version') != version:
        raise error(f'{kind!r} file version {_short(repr(tag.get("version")), 20)}, this code reads version {version}')
    missing = [k for k in required if k not in arrays]
    if missing:
        raise error(f'damaged {kind!r} file, missing {", ".join(missing)}')
    return arrays

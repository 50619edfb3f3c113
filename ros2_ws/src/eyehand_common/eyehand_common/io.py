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


def load_npz(path, kind, version=1, required=()):
    """Read a file written by :func:`save_npz`; return a dict of arrays.

    Raises :class:`ModelFileError` naming ``path`` when the file is missing,
    not an npz archive, of another ``kind`` or ``version``, or lacks one of
    the ``required`` arrays.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ModelFileError(f'{path}: no such file')
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ModelFileError(f'{path}: not a readable .npz file ({exc})') from None
    if FORMAT_KEY not in arrays:
        raise ModelFileError(f'{path}: not an eyehand file (no format tag); expected a {kind!r} file')
    try:
        tag = json.loads(str(arrays.pop(FORMAT_KEY)))
    except ValueError:
        raise ModelFileError(f'{path}: damaged format tag') from None
    if tag.get('kind') != kind:
        raise ModelFileError(f'{path}: is a {tag.get("kind")!r} file, expected {kind!r}')
    if tag.get('version') != version:
        raise ModelFileError(f'{path}: {kind!r} file version {tag.get("version")}, this code reads version {version}')
    missing = [k for k in required if k not in arrays]
    if missing:
        raise ModelFileError(f'{path}: damaged {kind!r} file, missing {", ".join(missing)}')
    return arrays

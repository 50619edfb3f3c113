import numpy as np
import pytest

from eyehand_common.io import ModelFileError, load_npz, save_npz
from eyehand_common.seeds import check_random_state, generator


def test_round_trip(tmp_path):
    path = save_npz(tmp_path / 'm.npz', 'thing', 2, weights=np.arange(6.0).reshape(2, 3))
    data = load_npz(path, 'thing', 2, required=('weights',))
    np.testing.assert_array_equal(data['weights'], np.arange(6.0).reshape(2, 3))
    assert list(tmp_path.iterdir()) == [tmp_path / 'm.npz']


@pytest.mark.parametrize('content, message', [
    (b'not a zip', r'not an \.npz archive \(no zip header\)'),
    (b'', r'empty file, not an \.npz archive'),
    (b'PK\x03\x04' + bytes(range(256)) * 4, r'truncated or damaged \.npz archive'),
    (bytes(range(256)) * 4, r'not an \.npz archive'),   # never "pickled"
])
def test_damaged_file_names_the_file(tmp_path, content, message):
    path = tmp_path / 'bad.npz'
    path.write_bytes(content)
    with pytest.raises(ModelFileError, match=message) as err:
        load_npz(path, 'thing')
    assert str(path) in str(err.value)


def test_foreign_and_wrong_files(tmp_path):
    np.savez(tmp_path / 'foreign.npz', a=np.zeros(2))
    with pytest.raises(ModelFileError, match='not an eyehand file'):
        load_npz(tmp_path / 'foreign.npz', 'thing')
    save_npz(tmp_path / 'other.npz', 'other', a=np.zeros(2))
    with pytest.raises(ModelFileError, match="is a 'other' file, expected 'thing'"):
        load_npz(tmp_path / 'other.npz', 'thing')
    with pytest.raises(ModelFileError, match='version 1, this code reads version 3'):
        load_npz(tmp_path / 'other.npz', 'other', 3)
    with pytest.raises(ModelFileError, match='missing b'):
        load_npz(tmp_path / 'other.npz', 'other', required=('a', 'b'))
    with pytest.raises(ModelFileError, match='no such file'):
        load_npz(tmp_path / 'absent.npz', 'thing')


def test_object_arrays_are_refused(tmp_path):
    np.savez(tmp_path / 'pickled.npz', a=np.array([{'x': 1}], dtype=object))
    with pytest.raises(ModelFileError, match="member 'a' holds Python objects"):
        load_npz(tmp_path / 'pickled.npz', 'thing')


def test_the_remedy_ends_every_error_line(tmp_path):
    (tmp_path / 'bad.npz').write_bytes(b'x')
    for path in (tmp_path / 'bad.npz', tmp_path / 'absent.npz', tmp_path):
        with pytest.raises(ModelFileError) as err:
            load_npz(path, 'thing', remedy=f'make_thing --output {path}')
        assert str(err.value).startswith(f'{path}: ') and str(err.value).endswith(
            f'; make a good one with: make_thing --output {path}')


def test_seed_streams_are_distinct_and_reproducible():
    a = generator(0, 'train').random(5)
    np.testing.assert_array_equal(a, generator(0, 'train').random(5))
    assert not np.allclose(a, generator(0, 'eval').random(5))
    assert not np.allclose(generator(1, 'train').random(5), generator(0, 'eval').random(5))
    with pytest.raises(ValueError, match='unknown seed stream'):
        generator(0, 'bogus')
    with pytest.raises(ValueError, match='seed must be >= 0'):
        generator(-1, 'train')
    g = np.random.default_rng(3)
    assert check_random_state(g) is g
    with pytest.raises(ValueError, match='random_state'):
        check_random_state('x')


def test_save_json_is_atomic(tmp_path):
    from eyehand_common.io import save_json
    path = tmp_path / 'sub' / 'r.json'
    save_json(path, {'a': 1})
    assert path.read_text() == '{\n  "a": 1\n}\n'
    with pytest.raises(TypeError):
        save_json(path, {'b': object()})
    assert path.read_text() == '{\n  "a": 1\n}\n'
    assert sorted(p.name for p in path.parent.iterdir()) == ['r.json']

import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.model import Dictionary, DictionaryError, default_dictionary, learn_dictionary


def test_default_dictionary_is_the_papers_shape():
    d = default_dictionary()
    assert (d.patch_size, d.num_fields) == (4, 100)
    assert d.meta["num_patches"] == 1_000_000
    assert np.unique(d.fields).size == 100
    d.check(CoreParams())


def test_round_trip(tmp_path):
    d = default_dictionary()
    d.save(tmp_path / "d.json")
    again = Dictionary.load(tmp_path / "d.json")
    assert np.array_equal(again.fields, d.fields) and again.patch_size == 4


def test_bits_round_trip():
    d = default_dictionary()
    assert np.array_equal(Dictionary.from_bits(d.bits()).fields, d.fields)
    # bit t = i*W + j: field value 1 is the top-left weight only
    assert Dictionary(4, np.array([1])).bits()[0, 0].tolist() == [1, 0, 0, 0]


@pytest.mark.parametrize("text, match", [
    ("not json", "not a dictionary file"),
    ('{"format": "other"}', '"format" must be "brfcore-dictionary"'),
    ('{"format": "brfcore-dictionary", "version": 7}', "version 7 is not supported"),
    ('{"format": "brfcore-dictionary", "version": 1, "patch_size": 4}', "corrupt dictionary file"),
    ('{"format": "brfcore-dictionary", "version": 1, "patch_size": 4, "num_fields": 2,'
     ' "fields": ["0x1"]}', "num_fields = 2 but 1 fields"),
    ('{"format": "brfcore-dictionary", "version": 1, "patch_size": 4, "num_fields": 1,'
     ' "fields": ["0x10000"]}', "out of range: allowed 0..2\\^16-1"),
    ('{"format": "brfcore-dictionary", "version": 1, "patch_size": 9, "num_fields": 1,'
     ' "fields": ["0x1"]}', "patch_size = 9 is out of range"),
    ('{"format": "brfcore-dictionary", "version": 1, "patch_size": 4, "num_fields": 1,'
     ' "fields": ["zz"]}', "corrupt dictionary file"),
])
def test_corrupt_files_raise(tmp_path, text, match):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(DictionaryError, match=match):
        Dictionary.load(path)


def test_truncated_file_raises(tmp_path):
    path = tmp_path / "cut.json"
    path.write_text(default_dictionary().to_json()[:200])
    with pytest.raises(DictionaryError, match="not a dictionary file"):
        Dictionary.load(path)


def test_learning_is_deterministic_and_seeded():
    p = CoreParams(num_fields=16)
    kw = dict(image_names=("camera", "coins"), num_patches=30_000, max_iter=100)
    a, b = learn_dictionary(p, seed=3, **kw), learn_dictionary(p, seed=3, **kw)
    c = learn_dictionary(p, seed=4, **kw)
    assert np.array_equal(a.fields, b.fields)
    assert not np.array_equal(a.fields, c.fields)
    share = a.meta["cluster_share"]
    assert share == sorted(share, reverse=True) and abs(sum(share) - 1) < 1e-3


def test_learned_fields_are_edges_not_noise():
    # On real images the largest clusters are structured: each field's bits
    # split the patch into connected halves far more often than random codes do.
    d = default_dictionary()
    bits = d.bits().astype(int)
    horizontal = np.abs(np.diff(bits, axis=2)).sum(axis=(1, 2))
    vertical = np.abs(np.diff(bits, axis=1)).sum(axis=(1, 2))
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 2, bits.shape)
    noise_changes = np.abs(np.diff(noise, axis=2)).sum(axis=(1, 2)) + \
        np.abs(np.diff(noise, axis=1)).sum(axis=(1, 2))
    assert (horizontal + vertical).mean() < 0.7 * noise_changes.mean()


def test_learning_rejects_too_few_patches():
    with pytest.raises(ValueError, match="num_patches = 10 is out of range: allowed 100"):
        learn_dictionary(CoreParams(), num_patches=10)

"""A dictionary of K binary receptive fields, its file format and the default one.

File format (JSON, UTF-8), ``format`` and ``version`` identify it::

    {"format": "brfcore-dictionary", "version": 1,
     "patch_size": 4, "num_fields": 100,
     "fields": ["0x8ce7", ...],            # K hexadecimal T-bit integers
     "meta": {...}}                         # free-form: how it was learned

Field k is a T = W*W bit integer whose bit t = i*W + j is the binary weight at
row i, column j of the receptive field: the bit order of a patch code.
"""

import json
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from .fileformat import JsonFile, read_document

__all__ = ["Dictionary", "DictionaryError", "default_dictionary"]

FORMAT = "brfcore-dictionary"
VERSION = 1


class DictionaryError(ValueError):
    """A dictionary file or array that does not follow the format."""


@dataclass(frozen=True)
class Dictionary(JsonFile):
    """K binary receptive fields of W x W bits, as T-bit integers (uint64)."""

    patch_size: int
    fields: np.ndarray
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        w = self.patch_size
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 2 <= w <= 8:
            raise DictionaryError(f"patch_size = {w!r} is out of range: allowed 2..8")
        fields_ = np.asarray(self.fields)
        if fields_.ndim != 1 or not 1 <= fields_.size <= 1024:
            raise DictionaryError(f"fields must be a 1-D array of 1..1024 codes, "
                                  f"not of shape {fields_.shape}")
        if not np.issubdtype(fields_.dtype, np.integer):
            raise DictionaryError(f"fields must be integers, not {fields_.dtype}")
        t = w * w
        if fields_.min() < 0 or (t < 64 and int(fields_.max()) >= 1 << t):
            raise DictionaryError(f"a field is out of range: allowed 0..2^{t}-1 for W = {w}")
        fields_ = fields_.astype(np.uint64)
        fields_.setflags(write=False)
        object.__setattr__(self, "patch_size", int(w))
        object.__setattr__(self, "fields", fields_)

    @property
    def num_fields(self):
        return self.fields.size

    def check(self, params):
        """Raise unless this dictionary fits the build parameters."""
        if self.patch_size != params.patch_size or self.num_fields != params.num_fields:
            raise DictionaryError(
                f"dictionary is W = {self.patch_size}, K = {self.num_fields} but the "
                f"parameters are W = {params.patch_size}, K = {params.num_fields}")
        return self

    def degenerate(self):
        """What is legal but suspect in this dictionary, one sentence each:
        fields of all zeros (no patch has that code: a patch's brightest
        pixel is never below its mean, so the field only counts a code's
        ones) and fields that duplicate an earlier one (their PFV bits are
        always equal: two all-ones fields, for instance). A single all-ones
        field is not listed: it is the flat patch's code, the field k-means
        learns for flat regions (the embedded dictionary's field 5). Empty
        when there is nothing to tell."""
        found = []

        def listed(indices):
            return ", ".join(map(str, indices[:8])) + (" ..." if len(indices) > 8 else "")

        zeros = np.flatnonzero(self.fields == 0).tolist()
        if zeros:
            found.append(f"field{'s' if len(zeros) > 1 else ''} {listed(zeros)} all zeros "
                         f"(no patch has that code)")
        seen, copies = {}, []
        for k, f in enumerate(self.fields.tolist()):
            if f in seen:
                copies.append(f"{k} = {seen[f]}")
            else:
                seen[f] = k
        if copies:
            found.append(f"{len(copies)} duplicate field{'s' if len(copies) > 1 else ''} "
                         f"({listed(copies)}: always the same PFV bit)")
        return found

    def bits(self):
        """The fields as a (K, W, W) array of 0/1."""
        w = self.patch_size
        t = np.arange(w * w, dtype=np.uint64)
        return ((self.fields[:, None] >> t) & np.uint64(1)).astype(np.uint8).reshape(-1, w, w)

    @classmethod
    def from_bits(cls, bits, meta=None):
        """From a (K, W, W) array of 0/1."""
        bits = np.asarray(bits)
        if bits.ndim != 3 or bits.shape[1] != bits.shape[2]:
            raise DictionaryError(f"bits must be of shape (K, W, W), not {bits.shape}")
        weights = np.uint64(1) << np.arange(bits.shape[1] ** 2, dtype=np.uint64)
        flat = (bits.reshape(bits.shape[0], -1) != 0).astype(np.uint64)
        return cls(bits.shape[1], (flat * weights).sum(axis=1, dtype=np.uint64), meta or {})

    def to_json(self):
        return json.dumps({
            "format": FORMAT, "version": VERSION,
            "patch_size": self.patch_size, "num_fields": self.num_fields,
            "fields": [hex(int(f)) for f in self.fields],
            "meta": self.meta,
        }, indent=1)

    @classmethod
    def from_json(cls, text):
        doc = read_document(text, FORMAT, VERSION, "dictionary", DictionaryError)
        try:
            fields_ = [int(f, 16) for f in doc["fields"]]
            w, k = doc["patch_size"], doc["num_fields"]
        except (KeyError, TypeError, ValueError) as e:
            raise DictionaryError(f"corrupt dictionary file: {type(e).__name__}: {e}") from None
        if len(fields_) != k:
            raise DictionaryError(f"corrupt dictionary file: num_fields = {k} but "
                                  f"{len(fields_)} fields")
        if any(f < 0 or f >= 1 << 64 for f in fields_):
            raise DictionaryError("corrupt dictionary file: a field is out of range")
        return cls(w, np.array(fields_, dtype=np.uint64), doc.get("meta", {}))


def default_dictionary():
    """The embedded dictionary: W = 4, K = 100, learned by ``brfcore learn``."""
    text = resources.files("brfcore").joinpath("data/default_dictionary.json").read_text()
    return Dictionary.from_json(text)

"""The header every brfcore JSON file carries: {"format": name, "version": n, ...}."""

import json

from ..outputs import write_text

__all__ = ["read_document", "JsonFile"]


def read_document(text, fmt, version, what, error=ValueError):
    """The JSON object of `text`, once its format and version are checked;
    `error` (with `what`, e.g. "dictionary", in its message) otherwise."""
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise error(f"not a {what} file: {e}") from None
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise error(f"not a {what} file: \"format\" must be \"{fmt}\"")
    if doc.get("version") != version:
        raise error(f"{what} version {doc.get('version')!r} is not supported: "
                    f"allowed {version}")
    return doc


class JsonFile:
    """save(path) and load(path) for a class with to_json() and from_json(text)."""

    def save(self, path):
        """Write the file (through a temporary name: brfcore.outputs)."""
        write_text(path, self.to_json() + "\n")

    @classmethod
    def load(cls, path):
        with open(path, "rb") as f:
            return cls.from_json(f.read())

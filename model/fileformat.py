"""The header every brfcore JSON file carries: {"format": name, "version": n, ...}."""

import json

__all__ = ["read_document"]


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

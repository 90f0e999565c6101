"""The files a command writes: checked before the work starts, written under a
temporary name in their own folder and renamed into place when complete.

A run that fails, is interrupted or is killed thus leaves the previous file
(or none) under the name, never a truncated one, and a bad output path is
refused before any work, not after it:

    out = check_output(args.output, suffixes=(".npy",))   # before the work
    ...
    with replacing(out, "wb") as f:                        # after it
        np.save(f, volume)

`Output` is the same for a file written as the work goes (one line per
frame): commit() renames what is written into place, keep_partial() beside
it (NAME.partial) when the run failed half-way, discard() drops it.
"""

import os
import secrets
from contextlib import contextmanager
from pathlib import Path

__all__ = ["check_output", "check_folder", "Output", "replacing", "replacing_path",
           "write_text", "write_bytes"]


def _probe(folder, path):
    """Raise OSError unless a file can be created in `folder` (for `path`)."""
    if not folder.is_dir():
        raise OSError(f"{folder}: no such folder (for {path})")
    probe = folder / f".{path.name}.{secrets.token_hex(4)}.probe"
    try:
        with open(probe, "x"):
            pass
    except OSError as e:
        raise OSError(f"{folder}: cannot write there (for {path}): "
                      f"{e.strerror or e}") from None
    probe.unlink()


def check_output(path, *, suffixes=None, new_folder=False):
    """`path` as a Path once a file can be written there: not a folder, in a
    folder that exists and takes new files (with `new_folder`, or that can be
    made: check_folder; for a default path under build/), with a name ending
    in one of `suffixes` (lower case, with the dot) when given. OSError or
    ValueError naming the path otherwise."""
    path = Path(path)
    if not path.name or path.is_dir():
        raise OSError(f"{path} is a folder: allowed a file name")
    if suffixes and path.suffix.lower() not in suffixes:
        raise ValueError(f"{path}: allowed a name ending in {', '.join(suffixes)}")
    if new_folder:
        check_folder(path.parent)
    else:
        _probe(path.parent, path)
    return path


def check_folder(path, *, make=False):
    """`path` as a Path of a folder that takes new files: one that exists, or
    whose nearest existing parent takes new folders (then it is made only
    with `make`: a run that fails leaves no empty folder). OSError naming it
    otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OSError(f"{path} is a file: allowed a folder")
    if make:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OSError(f"cannot make the folder {path}: {e.strerror or e}") from None
    base = path
    while not base.exists():
        if base.parent == base:
            break
        base = base.parent
    if not base.is_dir():
        raise OSError(f"{base} is a file: allowed a folder (for {path})")
    _probe(base, path / "x")
    return path


def _mode_bits():
    """The permissions of a new file under the process's umask."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class Output:
    """A file written to a temporary name beside `path` (same folder, same
    suffix, hidden) and renamed onto `path` by commit(); `path` is checked
    first (check_output). As a context manager: committed when the block
    ends, discarded when it raises.

    Parameters
    ----------
    path : str or Path
    mode : str
        "w" (text) or "wb"; None: no file is opened, `temp` is a name for a
        library that writes the file itself.
    suffixes : tuple of str, optional
        The allowed name endings (check_output).
    partial : str or Path, optional
        A visible temporary name instead of a hidden one, for a file written
        as a long run goes (NAME.partial): if the run is killed, what it
        had done is there.
    """

    def __init__(self, path, mode="w", *, suffixes=None, partial=None):
        if mode not in ("w", "wb", None):
            raise ValueError(f"mode = {mode!r}: allowed 'w', 'wb' or None")
        self.path = check_output(path, suffixes=suffixes)
        self.temp = Path(partial) if partial is not None else self.path.with_name(
            f".{self.path.name}.{secrets.token_hex(4)}.part{self.path.suffix}")
        if partial is not None and self.temp.parent != self.path.parent:
            raise ValueError(f"{partial}: allowed a name in the folder of {self.path}")
        kind = "w" if partial is not None else "x"          # a visible one may be left over
        self.file = None if mode is None else \
            open(self.temp, kind + "b") if mode == "wb" else \
            open(self.temp, kind, encoding="utf-8")
        self.done = False

    def commit(self):
        """Close the file and rename it onto `path`; `path`."""
        if self.file is not None:
            self.file.close()
        if not self.temp.exists():
            raise OSError(f"{self.path}: nothing was written")
        os.chmod(self.temp, _mode_bits())
        os.replace(self.temp, self.path)
        self.done = True
        return self.path

    def keep_partial(self):
        """Close the file and keep it beside `path` as NAME.partial (or the
        `partial` name given), `path` left as it was: what a run that failed
        half-way had done. That name."""
        if self.file is not None:
            self.file.close()
        partial = self.path.with_name(self.path.name + ".partial")
        if self.temp.name.startswith("."):             # a hidden name: made visible
            os.replace(self.temp, partial)
        else:
            partial = self.temp
        os.chmod(partial, _mode_bits())
        self.done = True
        return partial

    def discard(self):
        """Close the file and remove it; `path` is left as it was."""
        if self.file is not None:
            self.file.close()
        self.temp.unlink(missing_ok=True)
        self.done = True

    def __enter__(self):
        return self

    def __exit__(self, kind, value, trace):
        if not self.done:
            if kind is None:
                self.commit()
            else:
                self.discard()


@contextmanager
def replacing(path, mode="w", *, suffixes=None):
    """A file object whose content replaces `path` when the block ends
    without an error (an Output)."""
    with Output(path, mode, suffixes=suffixes) as out:
        yield out.file


@contextmanager
def replacing_path(path, *, suffixes=None):
    """A temporary path (same folder and suffix) for a library that writes a
    file by name; renamed onto `path` when the block ends without an error."""
    with Output(path, None, suffixes=suffixes) as out:
        yield out.temp


def write_text(path, text, *, suffixes=None):
    """`text` to `path` through a temporary name; `path` as a Path."""
    with Output(path, "w", suffixes=suffixes) as out:
        out.file.write(text)
    return out.path


def write_bytes(path, data, *, suffixes=None):
    """`data` to `path` through a temporary name; `path` as a Path."""
    with Output(path, "wb", suffixes=suffixes) as out:
        out.file.write(data)
    return out.path

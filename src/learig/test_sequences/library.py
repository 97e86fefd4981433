"""The sequence library shipped with learig (``learig sequences`` lists it)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from learig.errors import SequenceError
from learig.test_sequences.sequence import Sequence, load_sequence


def library_dir() -> Path:
    """Folder of the shipped sequence files."""
    return Path(str(resources.files("learig.test_sequences").joinpath("library")))


def library_files() -> list[Path]:
    """The shipped sequence files, by name."""
    return sorted(library_dir().glob("*.yaml"))


def library() -> list[Sequence]:
    """Every shipped sequence, loaded and validated."""
    return [load_sequence(p) for p in library_files()]


def find(name_or_file: str) -> Sequence:
    """A library sequence by name, or a sequence file by path.

    Raises
    ------
    SequenceError
        When it is neither; the message lists the library's names.
    """
    p = Path(name_or_file)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return load_sequence(p)
    for f in library_files():
        if f.stem == name_or_file:
            return load_sequence(f)
    names = ", ".join(f.stem for f in library_files())
    raise SequenceError(name_or_file, "", f"no such sequence file or library sequence; "
                        f"library: {names}")

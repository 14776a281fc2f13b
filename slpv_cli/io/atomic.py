"""Atomic output: every file (or bag folder) is written into a temporary folder beside its
target, then renamed."""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from slpv_cli.errors import OutputError


@contextlib.contextmanager
def folder_beside(target: Path, prefix: str, suffix: str = "") -> Iterator[Path]:
    """A fresh hidden folder beside `target`, removed at the end. An OS error (a parent that is
    a file, no permission, a full disk) → OutputError naming `target`."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        folder = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=target.parent))
    except OSError as err:
        raise os_error(target, err) from None
    try:
        yield folder
    except OSError as err:
        raise os_error(target, err) from None
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """Yield a path in a fresh hidden folder beside `target`; on success move what was written
    there (a file, or a folder such as a ROS 2 bag: it replaces a folder whole) over `target`."""
    with folder_beside(target, f".{target.name}.", ".part") as folder:
        new = folder / target.name
        yield new
        if new.is_dir() and target.is_dir() and not target.is_symlink():
            old = folder / ".replaced"
            target.rename(old)
            try:
                new.rename(target)
            except OSError:
                old.rename(target)  # put the previous folder back
                raise
        else:
            new.replace(target)


def os_error(path: Path, err: OSError) -> OutputError:
    """An OS error on an output as one line: the path and the reason."""
    if isinstance(err, OutputError):
        return err
    reason = err.strerror or str(err)
    if isinstance(err, FileExistsError | NotADirectoryError):
        blocker = next((p for p in [path, *path.parents] if p.exists() and not p.is_dir()), None)
        if blocker is not None and blocker != path:
            reason = f"{blocker} is a file, not a folder"
    return OutputError(f"{path}: cannot write: {reason}")


def write_text(target: Path, text: str) -> None:
    write_with(target, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_with(target: Path, writer: Callable[[Path], object]) -> None:
    with atomic_path(target) as tmp:
        writer(tmp)


def check_writable(
    targets: list[Path], force: bool, inputs: list[Path], folders: bool = False
) -> None:
    """Refuse to overwrite existing outputs without --force, and never touch an input.
    `folders`: the targets are folders (a ROS 2 bag), replaced whole with --force."""
    resolved_inputs = {p.resolve() for p in inputs}
    for t in targets:
        if t.resolve() in resolved_inputs:
            raise OutputError(f"{t}: is one of the inputs; choose another output path")
    existing = [t for t in targets if t.exists()]
    if existing and not force:
        raise OutputError(
            f"{existing[0]}: exists; pass --force to overwrite "
            f"({len(existing)} existing output file(s))"
        )
    for t in targets:
        if t.exists() and t.is_dir() != folders:
            raise OutputError(f"{t}: is a {'file' if folders else 'directory'}")
        if folders and t.is_dir() and any(t.iterdir()) and not (t / "metadata.yaml").is_file():
            raise OutputError(
                f"{t}: is a folder with files but not a ROS 2 bag (no metadata.yaml): it is not "
                "replaced; choose another --out"
            )

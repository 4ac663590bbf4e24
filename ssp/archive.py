"""Safe extraction of SSP archives and safe XML parsing."""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePosixPath
from typing import Iterator

from lxml import etree

MAX_TOTAL_SIZE = 2 * 1024**3  # 2 GiB uncompressed
MAX_RATIO = 200.0  # uncompressed / compressed for the archive as a whole
_COPY_CHUNK = 1 << 20


class ArchiveError(ValueError):
    """Raised for unsafe or malformed archives and XML documents."""


def _normalize_entry_name(name: str) -> PurePosixPath:
    """Validate a zip entry name and return it as a relative posix path."""
    if not name:
        raise ArchiveError("archive entry with empty name")
    if "\x00" in name:
        raise ArchiveError(f"archive entry {name!r}: NUL character in name")
    if "\\" in name:
        raise ArchiveError(f"archive entry {name!r}: backslash in name is not allowed")
    if name.startswith("/"):
        raise ArchiveError(f"archive entry {name!r}: absolute path is not allowed")
    first = name.split("/", 1)[0]
    if len(first) >= 2 and first[1] == ":":
        raise ArchiveError(f"archive entry {name!r}: drive-qualified path is not allowed")
    parts = [p for p in name.split("/") if p not in ("", ".")]
    if any(p == ".." for p in parts):
        raise ArchiveError(f"archive entry {name!r}: '..' path component is not allowed")
    if not parts:
        raise ArchiveError(f"archive entry {name!r}: empty path")
    return PurePosixPath(*parts)


def _is_symlink(info: zipfile.ZipInfo) -> bool:
    mode = (info.external_attr >> 16) & 0xFFFF
    return stat.S_ISLNK(mode)


def _check_entries(zf: zipfile.ZipFile) -> list[tuple[zipfile.ZipInfo, PurePosixPath]]:
    entries = []
    seen: dict[str, str] = {}
    total = 0
    total_compressed = 0
    for info in zf.infolist():
        rel = _normalize_entry_name(info.filename)
        if _is_symlink(info):
            raise ArchiveError(f"archive entry {info.filename!r}: symbolic links are not allowed")
        mode = (info.external_attr >> 16) & 0xFFFF
        if mode and stat.S_IFMT(mode) not in (0, stat.S_IFREG, stat.S_IFDIR):
            raise ArchiveError(f"archive entry {info.filename!r}: special file type is not allowed")
        if info.flag_bits & 0x1:
            raise ArchiveError(f"archive entry {info.filename!r}: encrypted entries are not supported")
        key = str(rel)
        if key in seen:
            raise ArchiveError(f"archive entry {info.filename!r}: duplicate entry name (also {seen[key]!r})")
        seen[key] = info.filename
        total += info.file_size
        total_compressed += info.compress_size
        if total > MAX_TOTAL_SIZE:
            raise ArchiveError(
                f"archive entry {info.filename!r}: total uncompressed size exceeds "
                f"{MAX_TOTAL_SIZE} bytes (possible zip bomb)")
        entries.append((info, rel))
    # a file entry must not also be used as a directory
    dirs = set()
    for info, rel in entries:
        for parent in rel.parents:
            if str(parent) != ".":
                dirs.add(str(parent))
    for info, rel in entries:
        if not info.is_dir() and str(rel) in dirs:
            raise ArchiveError(f"archive entry {info.filename!r}: file name clashes with a directory")
    if total > 0 and total / max(total_compressed, 1) > MAX_RATIO:
        raise ArchiveError(
            f"archive compression ratio {total / max(total_compressed, 1):.0f} exceeds "
            f"{MAX_RATIO:.0f} (possible zip bomb)")
    return entries


def check_archive(path) -> None:
    """Validate all entries of the zip archive ``path`` (names, symlinks, size/ratio,
    duplicates) without extracting anything; raise :class:`ArchiveError` if unsafe."""
    try:
        with zipfile.ZipFile(path) as zf:
            _check_entries(zf)
    except (zipfile.BadZipFile, OSError) as e:
        raise ArchiveError(f"cannot open archive {path}: {e}") from e


def extract_archive(path, dest_dir) -> Path:
    """Safely extract the zip archive ``path`` into the fresh, empty folder ``dest_dir``.

    All entries are validated before anything is written.  Returns the resolved
    destination folder.
    """
    path = Path(path)
    dest = Path(dest_dir)
    if not dest.is_dir():
        raise ArchiveError(f"destination {dest} is not an existing directory")
    if any(dest.iterdir()):
        raise ArchiveError(f"destination {dest} is not empty (use a fresh tempfile.mkdtemp() folder)")
    dest = dest.resolve()
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as e:
        raise ArchiveError(f"cannot open archive {path}: {e}") from e
    with zf:
        entries = _check_entries(zf)
        for info, rel in entries:
            target = dest.joinpath(*rel.parts)
            # defence in depth: the resolved target must stay within dest
            if os.path.commonpath([str(dest), os.path.abspath(target)]) != str(dest):
                raise ArchiveError(f"archive entry {info.filename!r}: escapes the destination folder")
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            if os.path.commonpath([str(dest), str(target.parent.resolve())]) != str(dest):
                raise ArchiveError(f"archive entry {info.filename!r}: escapes the destination folder")
            written = 0
            try:
                with zf.open(info) as src, open(target, "xb") as dst:
                    while True:
                        chunk = src.read(_COPY_CHUNK)
                        if not chunk:
                            break
                        written += len(chunk)
                        if written > info.file_size:
                            raise ArchiveError(
                                f"archive entry {info.filename!r}: more data than declared size")
                        dst.write(chunk)
            except (zipfile.BadZipFile, zlib.error, EOFError) as e:
                raise ArchiveError(f"archive entry {info.filename!r}: corrupt data: {e}") from e
            except FileExistsError as e:
                raise ArchiveError(f"archive entry {info.filename!r}: target exists already") from e
    return dest


@contextlib.contextmanager
def open_ssp(path) -> Iterator[Path]:
    """Extract the SSP archive into a temporary directory and yield that folder."""
    path = Path(path)
    if path.is_dir():
        # an already-extracted SSP folder: use it in place
        yield path.resolve()
        return
    tmp = tempfile.TemporaryDirectory(prefix="ssp_")
    try:
        folder = Path(tmp.name) / "ssp"
        folder.mkdir()
        yield extract_archive(path, folder)
    finally:
        try:
            tmp.cleanup()
        except OSError:
            shutil.rmtree(tmp.name, ignore_errors=True)


def safe_xml_parser() -> etree.XMLParser:
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                           dtd_validation=False, huge_tree=False, remove_comments=True)


def parse_xml(path) -> etree._ElementTree:
    """Parse an XML file without DTDs or entity expansion; refuse any DOCTYPE."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ArchiveError(f"cannot read XML file {path}: {e}") from e
    try:
        tree = etree.fromstring(data, parser=safe_xml_parser()).getroottree()
    except etree.XMLSyntaxError as e:
        raise ArchiveError(f"{path.name}: invalid XML: {e}") from e
    docinfo = tree.docinfo
    if docinfo.doctype or docinfo.internalDTD is not None or docinfo.externalDTD is not None:
        raise ArchiveError(f"{path.name}: DOCTYPE declarations are not allowed")
    return tree

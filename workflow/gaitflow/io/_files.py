"""Opening input files with errors that name the file (and line/column for XML)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from gaitflow.errors import DataError


def read_lines(path: str | Path) -> list[str]:
    """The file's lines (undecodable bytes replaced); DataError naming the file if unreadable."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise DataError(f"cannot read file: {exc.strerror or exc}", path=path) from exc
    return text.splitlines()


def parse_xml(path: str | Path, element: str, what: str) -> ET.Element:
    """The ``<element>`` (the root or its child) of an XML file, e.g. ``<Model>`` of an .osim.

    Malformed XML gives a DataError with the parser's line and column; a file without the
    element is a DataError saying it is not ``what``.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line, column = exc.position
        raise DataError(f"malformed XML: {exc}", path=path, line=line, column=column + 1) from exc
    except OSError as exc:
        raise DataError(f"cannot read file: {exc.strerror or exc}", path=path) from exc
    found = root if root.tag == element else root.find(element)
    if found is None:
        raise DataError(f"no <{element}> element: not {what}", path=path)
    return found

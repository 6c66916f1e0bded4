"""Message definitions for MCAP schemas, built exactly as rosbag2's MCAP storage builds them (Jazzy).

A schema of encoding `ros2msg` for `pkg/msg/Type` holds the text of the installed `Type.msg`, then,
once for every type it depends on (directly or through another dependency; depth first, each
dependency's own list in sorted order, every type once), a line of 80 `=`, a line `MSG: pkg/Type`
and that type's `.msg` text. Files are copied byte for byte (trailing newline kept), so the text
is the one `ros2 bag record -s mcap` writes. The `.msg` files are looked up in
`<prefix>/share/<pkg>/msg/` for every prefix of `AMENT_PREFIX_PATH` (ROS's own search order), then
in this Python's own prefix (the venv, where the PyPI ROS wheels put them).

No ROS import: this runs wherever the `.msg` files are.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path

SCHEMA_ENCODING = "ros2msg"
DELIMITER = "=" * 80 + "\n"

# rosbag2_storage_mcap's regular expressions, translated to Python's `re` (same semantics here:
# `^` matches only at the start of the text, `\s` includes newlines).
_TYPENAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
PRIMITIVE_TYPES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
    }
)


class DefinitionNotFoundError(LookupError):
    """A `.msg` file for a type is not installed in any prefix of the search path."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """('pkg', 'msg', 'Type') from 'pkg/msg/Type' or 'pkg/Type'; ValueError naming the value otherwise."""
    match = _TYPENAME.match(type_name)
    if match is None:
        raise ValueError(f"message type name {type_name!r} is not of the form 'pkg/msg/Type'")
    return match.group(1), (match.group(2) or "msg/").rstrip("/"), match.group(3)


def parse_dependencies(text: str, package: str) -> set[str]:
    """Non-primitive field types of a `.msg` text, package-qualified ('std_msgs/Header')."""
    deps: set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in PRIMITIVE_TYPES:
            continue
        deps.add(name if "/" in name else f"{package}/{name}")
    return deps


def default_search_path() -> list[Path]:
    """The prefixes of AMENT_PREFIX_PATH, in order (ROS's package search order), then this Python's prefix
    (where the PyPI ROS wheels install `share/`) if it is not among them."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if Path(sys.prefix) not in prefixes:
        prefixes.append(Path(sys.prefix))
    return prefixes


class MessageDefinitionCache:
    """Full schema texts by type name, read from the `.msg` files under `search_path` (default: AMENT_PREFIX_PATH)."""

    def __init__(self, search_path: Sequence[Path] | None = None) -> None:
        self.search_path = list(search_path) if search_path is not None else default_search_path()
        self._texts: dict[str, str] = {}

    def msg_file(self, type_name: str) -> Path:
        package, namespace, name = split_type_name(type_name)
        for prefix in self.search_path:
            candidate = prefix / "share" / package / namespace / f"{name}.msg"
            if candidate.is_file():
                return candidate
        where = os.pathsep.join(str(p) for p in self.search_path) or "(empty AMENT_PREFIX_PATH)"
        raise DefinitionNotFoundError(
            f"no {package}/{namespace}/{name}.msg under share/ of any prefix in {where} "
            "(is AMENT_PREFIX_PATH set to the ROS prefix, e.g. the venv?)"
        )

    def _text(self, type_name: str) -> str:
        if type_name not in self._texts:
            # bytes -> str without newline translation: the schema is the file, byte for byte.
            self._texts[type_name] = self.msg_file(type_name).read_bytes().decode("utf-8")
        return self._texts[type_name]

    def full_text(self, type_name: str, max_depth: int = 50) -> str:
        """The schema data rosbag2 writes for `type_name` ('pkg/msg/Type')."""
        seen: set[str] = set()

        def append(name: str, depth: int) -> str:
            if depth <= 0:
                raise RecursionError(f"message definition of {type_name!r} nests deeper than {max_depth}")
            text = self._text(name)
            result = text
            for dep in sorted(parse_dependencies(text, split_type_name(name)[0])):
                if dep not in seen:
                    seen.add(dep)
                    result += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dep, depth - 1)
            return result

        return append(type_name, max_depth)

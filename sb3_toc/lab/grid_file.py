"""
Reading a grid file (:mod:`sb3_toc.lab.sweep`): its text, into the mapping the sweep checks.

A grid file is YAML, or JSON when its name ends in ``.json``. An error in it (a syntax error, text that is not UTF-8,
a key given twice in one mapping, of which YAML and JSON readers would keep the last) is one line naming the file
and, where the reader tells them, the line and column: pyyaml's safe loader is subclassed to refuse a key given
twice, and JSON text, whose reader keeps the last, is scanned for one by its tokens.

Reading YAML needs pyyaml (the ``sweep`` extra: ``pip install -e ".[sweep]"``).
"""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path
from typing import Any


def read_grid_file(path: Path) -> dict[str, Any]:
    """
    Read a grid file's text into its mapping, refusing a key given twice (which YAML and JSON readers keep the last of).

    :param path: a YAML file, or a JSON one (``.json``)
    :return: the mapping it holds
    :raises FileNotFoundError: if there is no such file
    :raises ImportError: for a YAML file without pyyaml
    :raises ValueError: in one line naming the file (and the line and column where the parser tells them) for text
        that is not UTF-8, a syntax error, a key given twice in one mapping, or anything but a mapping at the top
    """
    if not path.is_file():
        raise FileNotFoundError(f"grid file {path} does not exist")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise ValueError(
            f"{grid_file_location(path, line)}: not UTF-8 text (byte {data[error.start]:#04x}): a grid file is YAML or "
            f"JSON text, not a binary file"
        ) from error
    loaded = _parse_json(path, text) if path.suffix.lower() == ".json" else _parse_yaml(path, text)
    if not isinstance(loaded, dict):
        raise ValueError(
            f"grid file {path} must hold a mapping of sweep options (name, logdir, grid, ...), got {loaded!r}"
        )
    return loaded


def grid_file_location(path: Path, line: int | None = None, column: int | None = None) -> str:
    """:return: ``grid file PATH, line L, column C`` (as much of it as is known)"""
    return f"grid file {path}" + (f", line {line}" if line else "") + (f", column {column}" if column else "")


@functools.cache
def _unique_key_loader() -> type:
    """:return: pyyaml's safe loader, refusing a key given twice in one mapping (which it would keep the last of)"""
    import yaml

    class UniqueKeyLoader(yaml.SafeLoader):
        def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
            first_lines: dict[Any, int] = {}
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # a merge (<<: *anchor) may give a key again, as may a mapping as a key
                key, line = self.construct_object(key_node), key_node.start_mark.line + 1
                if key in first_lines:
                    raise yaml.constructor.ConstructorError(
                        problem=f"key {key!r} given twice in one mapping (first at line {first_lines[key]}, again "
                        f"at line {line}): give each key once",
                        problem_mark=key_node.start_mark,
                    )
                first_lines[key] = line
            return super().construct_mapping(node, deep=deep)

    return UniqueKeyLoader


def _parse_yaml(path: Path, text: str) -> Any:
    try:
        import yaml
    except ImportError as error:
        raise ImportError('sweeps read YAML with pyyaml: pip install -e ".[sweep]"') from error
    try:
        return yaml.load(text, Loader=_unique_key_loader())
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        problem = error.problem or error.context
        if error.problem and error.context:
            at = f" at line {error.context_mark.line + 1}" if error.context_mark else ""
            problem += f" ({error.context}{at})"
        where = grid_file_location(path, mark.line + 1, mark.column + 1) if mark else grid_file_location(path)
        raise ValueError(f"{where}: {problem}") from error
    except yaml.reader.ReaderError as error:  # a character YAML does not accept (a control character)
        line = text.count("\n", 0, error.position) + 1
        column = error.position - text.rfind("\n", 0, error.position)
        raise ValueError(f"{grid_file_location(path, line, column)}: {str(error).splitlines()[0]}") from error


#: The tokens of JSON text that tell where its keys are: strings, brackets and colons.
_JSON_TOKENS = re.compile(r'"(?:[^"\\]|\\.)*"|[{}\[\]:]')


def _parse_json(path: Path, text: str) -> Any:
    try:
        loaded = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{grid_file_location(path, error.lineno, error.colno)}: {error.msg}") from error
    # json keeps the last of a key given twice; find the first such key in one object, with its lines.
    opened: list[dict[str, int]] = []  # per open bracket, the keys (of an object) and their lines
    tokens = list(_JSON_TOKENS.finditer(text))
    for token, following in zip(tokens, [*tokens[1:], None]):
        kind = token.group()
        if kind in ("{", "["):
            opened.append({})
        elif kind in ("}", "]"):
            opened.pop()
        elif following is not None and following.group() == ":":  # a key: a string and its colon, in an object
            keys, key, line = opened[-1], json.loads(kind), text.count("\n", 0, token.start()) + 1
            if key in keys:
                column = token.start() - text.rfind("\n", 0, token.start())
                raise ValueError(
                    f"{grid_file_location(path, line, column)}: key {key!r} given twice in one object (first at line "
                    f"{keys[key]}, again at line {line}): give each key once"
                )
            keys[key] = line
    return loaded

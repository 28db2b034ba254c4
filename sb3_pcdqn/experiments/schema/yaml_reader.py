"""Reading YAML config files safely, with the line of every key for error messages.

Nothing in a file is ever evaluated: documents are loaded with ``yaml.safe_load`` semantics, and tags
that would construct Python objects (``!!python/...``) are refused. Before anything is loaded, a file
that is not a regular file or is larger than :data:`MAX_FILE_BYTES`, nesting deeper than
:data:`MAX_DEPTH` levels, aliases that expand to more than :data:`MAX_VALUES` values, keys that are
lists or mappings, duplicate keys and integers too long to read are refused. Every error is a
:class:`~sb3_pcdqn.errors.ConfigError` naming the file and, where YAML gives one, the line.

Configs that come from someone else's file (a saved model's) are read with :func:`read_config_bytes`
(a size limit of the caller's, no blocking on a FIFO) and :func:`parse_yaml` (the same checks), and
quoted in messages through :func:`flat` and :func:`show` (one line, control characters out, bounded).
"""

from __future__ import annotations

import os
import re
import reprlib
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any, cast

import yaml

from sb3_pcdqn.errors import ConfigError, one_line, short_repr

MAX_FILE_BYTES = 1 << 20  # a config file larger than this is not one
MAX_DEPTH = 32  # nesting levels of a config document
MAX_VALUES = 100_000  # nodes of a document with its aliases expanded


def dotted(path: tuple[Any, ...]) -> str:
    """A key path as messages write it: ``variants.pcdqn.env.size``."""
    return ".".join(_key_text(p) for p in path)


def _key_text(key: Any) -> str:
    """A key as it appears in a key path: as written when it is a short plain name, else its short repr."""
    if isinstance(key, str) and key and key.isprintable() and key == key.strip() and len(key) <= 60:
        return key
    return short_repr(key)


def line_of(lines: Mapping[tuple[Any, ...], int], path: tuple[Any, ...]) -> int | None:
    """The line of key path ``path`` (or of the nearest key above it that has one), else None."""
    while path:
        if path in lines:
            return lines[path]
        path = path[:-1]
    return None


_INT_TAG, _MERGE_TAG = "tag:yaml.org,2002:int", "tag:yaml.org,2002:merge"
_MAX_INT_DIGITS = 4000  # Python refuses to read longer integers (sys.int_info.default_max_str_digits)


def check_nesting(text: str, source: str) -> None:
    """Refuse a document nested more than MAX_DEPTH levels deep, before PyYAML's recursive composer sees it."""
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise ConfigError(f"nested more than {MAX_DEPTH} levels deep", source, None,
                                  event.start_mark.line + 1)
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def compose_lines(text: str, source: str) -> dict[tuple[Any, ...], int]:
    """Map every key path of the document to its 1-based line; refuse duplicate and non-scalar keys,
    integers too long to read, and documents whose aliases nest too deep or expand too far."""
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    lines: dict[tuple[Any, ...], int] = {}
    constructor = yaml.constructor.SafeConstructor()
    visited = 0
    nodes: set[int] = set()  # the collections walked: one met twice is an alias's
    aliased = False

    def key_of(node: yaml.Node, path: tuple[Any, ...]) -> Any:
        line = node.start_mark.line + 1
        if not isinstance(node, yaml.ScalarNode):
            raise ConfigError("a key must be a plain name, not a list or mapping", source, dotted(path) or None, line)
        check_scalar(node, path)
        if node.tag == _MERGE_TAG:  # ``<<: *base`` merges a mapping in (YAML 1.1 merge key)
            return "<<"
        key = constructor.construct_object(node)
        try:
            hash(key)
        except TypeError:  # pragma: no cover - scalars construct to hashable values
            raise ConfigError("a key must be a plain name", source, dotted(path) or None, line) from None
        return key

    def check_scalar(node: yaml.Node, path: tuple[Any, ...]) -> None:
        if node.tag == _INT_TAG and len(node.value) > _MAX_INT_DIGITS:
            raise ConfigError(f"an integer of {len(node.value)} digits is too long to read", source,
                              dotted(path) or None, node.start_mark.line + 1)

    def walk(node: yaml.Node, path: tuple[Any, ...], depth: int) -> None:
        nonlocal visited, aliased
        visited += 1
        if isinstance(node, yaml.CollectionNode):
            aliased = aliased or id(node) in nodes
            nodes.add(id(node))
        if visited > MAX_VALUES:
            what = "expands to" if aliased else "holds"
            raise ConfigError(f"the document {what} more than {MAX_VALUES} values{' (through its aliases)' * aliased}",
                              source, dotted(path) or None, node.start_mark.line + 1)
        if depth > MAX_DEPTH:
            raise ConfigError(f"nested more than {MAX_DEPTH} levels deep (through its aliases)", source,
                              dotted(path) or None, node.start_mark.line + 1)
        lines[path] = node.start_mark.line + 1
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, value_node in node.value:
                key = key_of(key_node, path)
                if key in seen:
                    raise ConfigError(f"duplicate key {short_repr(key)}", source, dotted((*path, key)),
                                      key_node.start_mark.line + 1)
                seen.add(key)
                walk(value_node, (*path, key), depth + 1)
                lines[(*path, key)] = key_node.start_mark.line + 1
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                walk(item, (*path, i), depth + 1)
        else:
            check_scalar(node, path)

    if root is not None:
        walk(root, (), 0)
    return lines


def read_yaml(path: str | Path) -> tuple[Any, dict[tuple[Any, ...], int]]:
    """Safe-load a YAML file and the line of every key; errors are :class:`ConfigError`.

    Nothing is ever evaluated (tags such as ``!!python/object`` are refused), and a file that is
    not a regular file, larger than 1 MiB, nested deeper than 32 levels or whose aliases expand to
    more than 100000 values is refused before it is loaded.
    """
    source = one_line(str(path))
    try:
        file = Path(path)
        if not file.exists():
            raise ConfigError("no such file", source)
        if not file.is_file():
            raise ConfigError("not a regular file", source)
        if file.stat().st_size > MAX_FILE_BYTES:
            raise ConfigError(f"larger than {MAX_FILE_BYTES >> 20} MiB: not a config file", source)
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError, ValueError) as err:  # ValueError: a NUL character in the name
        if isinstance(err, ConfigError):
            raise
        reason = err.strerror if isinstance(err, OSError) and err.strerror else err  # without the file name again
        raise ConfigError(f"cannot read: {reason}", source) from None
    try:
        check_nesting(text, source)
        lines = compose_lines(text, source)
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        what = " ".join(str(p) for p in (err.context, err.problem) if p)
        raise ConfigError(f"malformed YAML: {what}", source, None, mark.line + 1 if mark else None) from None
    except yaml.reader.ReaderError as err:
        char = f"#x{err.character:04x}" if isinstance(err.character, int) else repr(err.character)
        raise ConfigError(f"malformed YAML: unacceptable character {char} at position {err.position}: {err.reason}",
                          source) from None
    except yaml.YAMLError as err:  # pragma: no cover - PyYAML's errors are marked or reader errors
        raise ConfigError(f"malformed YAML: {err}", source) from None
    return data, lines


# ---------------------------------------------------------------------------- texts of untrusted files
_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60


def flat(text: object, limit: int = 300) -> str:
    """``text`` on one line: control characters and whitespace runs become one space, then cut to ``limit``."""
    one = " ".join(re.sub(r"\x1b\[[0-9;]*m|[\x00-\x1f\x7f]", " ", str(text)).split())
    return one if len(one) <= limit else one[: limit - 3] + "..."


def show(value: Any) -> str:
    """A short one-line repr of a value read from a file (bounded even for huge or self-referencing ones)."""
    return flat(_REPR.repr(value), limit=120)


def size_text(n: int) -> str:
    """A limit in words: ``1 GiB``, ``256 KiB`` (limits are powers of two)."""
    for unit, shift in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if n >= 1 << shift:
            return f"{n >> shift} {unit}"
    return f"{n} bytes"


def read_config_bytes(path: Path, limit: int) -> bytes:
    """The bytes of a config file, refused unread if it is not a regular file or holds more than ``limit``
    bytes (opened without blocking, so a FIFO put in its place cannot stall the reader). Errors are
    one-line ``ValueError`` s naming the file (a missing one: ``FileNotFoundError``)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such file") from None
    except (OSError, ValueError) as e:  # ValueError: a NUL character in the name
        raise ValueError(f"{path}: cannot be read ({getattr(e, 'strerror', None) or e})") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise ValueError(f"{path}: is a folder, not a config file")
        raise ValueError(f"{path}: not a regular file, so not a config file")
    with open(fd, "rb") as f:
        try:
            text = f.read(limit + 1)
        except OSError as e:
            raise ValueError(f"{path}: cannot be read ({e.strerror or e})") from None
    if len(text) > limit:
        raise ValueError(f"{path}: more than the {size_text(limit)} a config file may take")
    return text


def parse_yaml(text: bytes, source: str) -> Any:
    """``text`` by ``yaml.safe_load``, after this module's checks (nesting, aliases, keys); a bad document is a
    one-line ``ValueError`` (or :class:`~sb3_pcdqn.errors.ConfigError`) naming ``source``."""
    try:
        stream = cast(str, text)  # PyYAML reads bytes as it reads text, detecting the encoding
        check_nesting(stream, source)
        compose_lines(stream, source)
        return yaml.safe_load(text)
    except ConfigError:
        raise
    except Exception as e:  # YAMLError, and ValueError (a bad date), RecursionError (deep nesting), ...
        raise ValueError(f"{source}: not valid YAML ({flat(e)})") from None

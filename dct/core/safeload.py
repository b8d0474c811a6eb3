"""Reading the YAML and JSON documents dct is handed (recipes, `--set` values, sweep specs, run records,
policy metadata): plain data only, a size cap, a nesting-depth guard and integers of bounded length, each
refused with one error that names the document and where in it. Neither parser recurses into the
document, so no input reaches Python's recursion limit, and no input takes long: the caps bound the work.
"""

from __future__ import annotations

import json
import re
from typing import Any

import orjson
import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.events import AliasEvent
from yaml.nodes import MappingNode, ScalarNode, SequenceNode
from yaml.resolver import BaseResolver, Resolver

MAX_DEPTH = 100  # recipes nest 5 levels; a deeper document is a mistake or an attack
MAX_YAML_CHARS = 1 << 20  # 1 MiB: building Python objects runs at ~1 MB/s, and recipes are a few kB
MAX_JSON_BYTES = 10 << 20  # 10 MiB: run records and metrics are kB, a long training's curve a few MB
MAX_INT_DIGITS = 100  # no field takes an integer near 2**64; a longer one is refused before it is converted
MAX_NODES = 1_000_000  # values in a document, every use of an alias counted (no "billion laughs")

try:  # libyaml's parser: ~5x faster than PyYAML's own, and an event loop (it does not recurse either)
    from yaml.cyaml import CParser as _Parser
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    from yaml.parser import Parser
    from yaml.reader import Reader
    from yaml.scanner import Scanner

    class _Parser(Reader, Scanner, Parser):  # type: ignore[no-redef]
        def __init__(self, stream):
            Reader.__init__(self, stream)
            Scanner.__init__(self)
            Parser.__init__(self)


class Refused(ValueError):
    """What is wrong with a document, without its name (the loader's caller prefixes it)."""


def _where(path: list[str]) -> str:
    text = "".join(path).lstrip(".")
    return text if len(path) <= 6 else "".join(path[:5]).lstrip(".") + "..."


class _GuardedComposer(Composer):
    """PyYAML's composer, counting how deep it is and where: it refuses a collection more than MAX_DEPTH
    levels down and an integer longer than MAX_INT_DIGITS before either is built, naming the field."""

    def __init__(self) -> None:
        super().__init__()
        self._path: list[str] = []
        self._aliases = False

    def compose_node(self, parent, index):
        if isinstance(parent, MappingNode):
            self._path.append(f".{index.value[:40]}" if isinstance(index, ScalarNode) else ".?")
        elif isinstance(parent, SequenceNode):
            self._path.append(f"[{index}]")
        else:
            self._path.append("")
        try:
            if len(self._path) > MAX_DEPTH:
                raise Refused(f"nested deeper than {MAX_DEPTH} levels (at {_where(self._path)})")
            if self.check_event(AliasEvent):
                self._aliases = True
            node = super().compose_node(parent, index)
            if isinstance(node, ScalarNode) and node.tag == "tag:yaml.org,2002:int" and len(node.value) > MAX_INT_DIGITS:
                where = _where(self._path)
                raise Refused(f"{where + ': ' if where else ''}an integer of {len(node.value):,} digits "
                              f"(at most {MAX_INT_DIGITS})")
            return node
        finally:
            self._path.pop()


def _measure(node, depth: int, memo: dict[int, tuple[int, int]]) -> tuple[int, int]:
    """(values, levels) of a node with its aliases expanded; Refused past MAX_DEPTH (a node that holds
    itself is infinitely deep) or MAX_NODES. Shared nodes are measured once."""
    if depth > MAX_DEPTH:
        raise Refused(f"nested deeper than {MAX_DEPTH} levels (through aliases)")
    known = memo.get(id(node))
    if known is None:
        if isinstance(node, SequenceNode):
            children = node.value
        elif isinstance(node, MappingNode):
            children = [n for pair in node.value for n in pair]
        else:
            children = []
        size, height = 1, 0
        for child in children:
            s, h = _measure(child, depth + 1, memo)
            size, height = size + s, max(height, h + 1)
            if size > MAX_NODES:
                raise Refused(f"more than {MAX_NODES:,} values once its aliases are expanded")
        known = memo[id(node)] = (size, height)
    if depth + known[1] > MAX_DEPTH:
        raise Refused(f"nested deeper than {MAX_DEPTH} levels (through aliases)")
    return known


class _StrictConstructor(SafeConstructor):
    """Plain data only (SafeConstructor), a duplicate or unhashable key refused."""


def _construct_mapping(loader: SafeConstructor, node: MappingNode, deep: bool = False) -> dict:
    seen: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        try:
            hash(key)
        except TypeError:
            raise Refused(f"line {line}: a mapping key must be a plain value, not a {type(key).__name__}") from None
        if key in seen:
            raise Refused(f"duplicate key {key!r} at line {line}")
        seen[key] = loader.construct_object(value_node, deep=deep)
    return seen


_StrictConstructor.add_constructor(BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


class _StrictResolver(Resolver):
    """YAML 1.1's resolver, also reading `1e-3` (no dot) as a float, as YAML 1.2 does."""


_StrictResolver.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)"
        r"|\.[0-9_]+(?:[eE][-+][0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
    ),
    list("-+0123456789."),
)


class StrictLoader(_Parser, _GuardedComposer, _StrictConstructor, _StrictResolver):
    """libyaml's parser, the guarded composer, the strict constructor and the 1.2-style float resolver."""

    def __init__(self, stream) -> None:
        _Parser.__init__(self, stream)
        _GuardedComposer.__init__(self)
        _StrictConstructor.__init__(self)
        _StrictResolver.__init__(self)

    # the Python composer's entry points, not libyaml's (which would bypass the guard)
    get_single_node = Composer.get_single_node
    compose_document = Composer.compose_document
    check_node = Composer.check_node
    get_node = Composer.get_node

    def get_single_data(self) -> Any:
        node = self.get_single_node()
        if node is None:
            return None
        if self._aliases:
            _measure(node, 0, {})
        return self.construct_document(node)


def load_yaml(text: str, source: str, error: type[Exception]) -> Any:
    """The plain data of one YAML document, or `error` saying "`source`: what is wrong (where)"."""
    if len(text) > MAX_YAML_CHARS:
        raise error(f"{source}: {len(text):,} characters of YAML, at most {MAX_YAML_CHARS:,}")
    loader = StrictLoader(text)
    try:
        return loader.get_single_data()
    except Refused as exc:  # "[2]: ..." of a document that is a list reads best as source[2]
        raise error(f"{source}{'' if str(exc).startswith('[') else ': '}{exc}") from None
    except yaml.YAMLError as exc:
        if "flow level" in str(exc):  # libyaml's own nesting limit, met before the guard's
            raise error(f"{source}: nested deeper than {MAX_DEPTH} levels") from None
        raise error(f"{source}: not valid YAML: {str(exc).splitlines()[0]}") from None
    except (ValueError, TypeError, OverflowError) as exc:  # a constructor's (`!!int x`, a date 2020-13-45)
        raise error(f"{source}: not valid YAML: {exc}") from None
    finally:
        loader.dispose()


def json_depth_problem(value: Any) -> str | None:
    """Why a parsed JSON value is too deep, or None (walked without recursion, containers only)."""
    stack = [(value, 1)] if isinstance(value, dict | list) else []
    while stack:
        item, depth = stack.pop()
        if depth > MAX_DEPTH:
            return f"nested deeper than {MAX_DEPTH} levels"
        children = item.values() if isinstance(item, dict) else item
        stack.extend((c, depth + 1) for c in children if isinstance(c, dict | list))
    return None


def load_json(data: bytes | str, source: str, error: type[Exception]) -> Any:
    """The data of one JSON document (NaN and Infinity read as Python writes them), or `error` saying
    "`source`: what is wrong"."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    if len(raw) > MAX_JSON_BYTES:
        raise error(f"{source}: {len(raw):,} bytes of JSON, at most {MAX_JSON_BYTES:,}")
    try:
        value = orjson.loads(raw)  # ~5x faster than json; refuses NaN, Infinity and integers past 64 bits
    except orjson.JSONDecodeError:
        return _json_loads(raw, source, error)  # json reads those as Python writes them, or says what is wrong
    # fewer brackets than MAX_DEPTH cannot nest deeper: most records skip the count
    if raw.count(b"[") + raw.count(b"{") > MAX_DEPTH and _bracket_depth(raw) > MAX_DEPTH:
        raise error(f"{source}: nested deeper than {MAX_DEPTH} levels")
    return value


_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')


def _bracket_depth(raw: bytes) -> int:
    """How deep the brackets of a valid JSON text nest, its strings taken out first (in C, not a Python
    walk over every value: a metrics record holds thousands)."""
    import numpy as np

    step = np.zeros(256, dtype=np.int32)
    step[[0x5B, 0x7B]], step[[0x5D, 0x7D]] = 1, -1  # [ { open, ] } close
    codes = np.frombuffer(_JSON_STRING.sub(b"", raw), dtype=np.uint8)
    return int(np.cumsum(step[codes]).max(initial=0))


def _json_loads(data: bytes | str, source: str, error: type[Exception]) -> Any:
    try:
        value = json.loads(data)
    except RecursionError:
        raise error(f"{source}: nested deeper than {MAX_DEPTH} levels") from None
    except UnicodeDecodeError as exc:
        raise error(f"{source}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except json.JSONDecodeError as exc:
        raise error(f"{source} is not JSON ({exc.msg} at byte {exc.pos})") from None
    except ValueError as exc:  # an integer too long to convert
        raise error(f"{source} is not JSON ({str(exc).split(';')[0]})") from None
    problem = json_depth_problem(value)
    if problem:
        raise error(f"{source}: {problem}")
    return value

"""Parse YAML keeping PyYAML's node tree, so a validation error's location maps back to a line.

pydantic reports where a value failed as a ``loc`` tuple of keys and list indices (plus the tags of
discriminated unions, which are not in the document). Walking the composed node tree along that tuple
finds the node that holds the bad value, and its start mark gives the line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from missions.errors import Issue, MissionError


@dataclass(frozen=True, slots=True)
class Located:
    line: int  # 1-based
    field: str  # "legs[2].speed_mps", without union tags


class YamlDocument:
    """One YAML document: the plain data (for pydantic) and the node tree (for line numbers)."""

    def __init__(self, text: str, path: str) -> None:
        self.path = path
        loader = yaml.SafeLoader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                raise MissionError.single(path, 1, "", "the file is empty")
            self._check_duplicate_keys(node)
            self.data: Any = loader.construct_document(node)
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            line = mark.line + 1 if mark is not None else None
            problem = " ".join(p for p in (exc.context, exc.problem) if p)
            raise MissionError.single(path, line, "", f"YAML syntax error: {problem}") from exc
        except yaml.YAMLError as exc:
            raise MissionError.single(path, None, "", f"YAML error: {exc}") from exc
        finally:
            loader.dispose()
        self.root: Node = node

    def _check_duplicate_keys(self, node: Node) -> None:
        # PyYAML silently keeps the last of two equal keys; a mission file with two `speed_mps` is a typo.
        issues: list[Issue] = []
        stack = [node]
        while stack:
            n = stack.pop()
            if isinstance(n, MappingNode):
                seen: dict[str, int] = {}
                for k, v in n.value:
                    if isinstance(k, ScalarNode):
                        if k.value in seen and k.value != "<<":
                            issues.append(
                                Issue(self.path, k.start_mark.line + 1, k.value,
                                      f"duplicate key (first given on line {seen[k.value]})"))
                        seen.setdefault(k.value, k.start_mark.line + 1)
                    stack.append(v)
            elif isinstance(n, SequenceNode):
                stack.extend(n.value)
        if issues:
            raise MissionError(sorted(issues, key=lambda i: i.line or 0))

    def locate(self, loc: tuple[int | str, ...], *, point_at_key: bool = False) -> Located:
        """Line and dotted field name of ``loc``.

        Items that match nothing in the document are union tags and are skipped, except the last one,
        which is a missing key (reported at its parent's line) or, with ``point_at_key``, an unknown key
        (reported at the key itself).
        """
        node = self.root
        line = node.start_mark.line + 1
        parts: list[str] = []
        for i, item in enumerate(loc):
            last = i == len(loc) - 1
            child = None
            if isinstance(node, MappingNode) and isinstance(item, str):
                for k, v in node.value:
                    if isinstance(k, ScalarNode) and k.value == item:
                        child = k if (last and point_at_key) else v
                        break
            elif isinstance(node, SequenceNode) and isinstance(item, int) and 0 <= item < len(node.value):
                child = node.value[item]
            if child is None:
                if last:
                    parts.append(f"[{item}]" if isinstance(item, int) else str(item))
                continue  # a union tag, not a document key
            parts.append(f"[{item}]" if isinstance(item, int) else str(item))
            node = child
            line = node.start_mark.line + 1
        field = ".".join(parts).replace(".[", "[")
        return Located(line, field)

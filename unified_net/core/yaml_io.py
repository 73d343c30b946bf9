"""Reading YAML safely: PyYAML's safe constructors (plain data only, no `!!python` tags), with
a key given twice in one mapping refused and alias expansion bounded.

In: YAML text or a file path. Out: plain data (dict, list, str, int, float, bool, None), or
YAMLError naming the line. Aliases are legitimate (TORSO-21 files share one `metadata` mapping
per camera), but a chain of them expands exponentially (678 bytes took more than 5 GB to walk):
the document's size with every alias expanded is bounded by MAX_EXPANDED_NODES.
"""

from __future__ import annotations

from pathlib import Path

import yaml

MAX_EXPANDED_NODES = 5_000_000  # a 100 MB annotation file has fewer than this many scalars

_Base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the C parser where present: annotation files are big


class BoundedSafeLoader(_Base):
    """SafeLoader that refuses duplicate keys and documents that expand beyond MAX_EXPANDED_NODES."""

    def construct_document(self, node):
        _check_expansion(node)
        return super().construct_document(node)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if isinstance(key_node, yaml.ScalarNode):
                    key = key_node.value
                    if key in seen and key_node.tag != "tag:yaml.org,2002:merge":
                        raise yaml.constructor.ConstructorError(None, None, f"key {key!r} is given twice in one mapping (first on line {seen[key] + 1})", key_node.start_mark)
                    seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def _check_expansion(root) -> None:
    """YAMLError when `root` with every alias expanded has more than MAX_EXPANDED_NODES nodes.
    Shared nodes are counted once per reference, from a memo (the walk itself stays linear)."""
    sizes: dict[int, int] = {}
    visiting: set[int] = set()  # on the current path: a recursive alias counts once
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        if id(node) in sizes or (not done and id(node) in visiting):
            continue
        children = [] if isinstance(node, yaml.ScalarNode) else [c for pair in node.value for c in pair] if isinstance(node, yaml.MappingNode) else list(node.value)
        if not done:
            visiting.add(id(node))
            stack.append((node, True))
            stack.extend((c, False) for c in children if id(c) not in sizes and id(c) not in visiting)
            continue
        visiting.discard(id(node))
        total = 1 + sum(sizes.get(id(c), 1) for c in children)
        if total > MAX_EXPANDED_NODES:
            raise yaml.YAMLError(f"the document expands to more than {MAX_EXPANDED_NODES:,} nodes through its aliases (line {node.start_mark.line + 1}); refused")
        sizes[id(node)] = total


def load_yaml(text: str):
    """YAML text -> plain data (see the module docstring)."""
    return yaml.load(text, Loader=BoundedSafeLoader)


def load_yaml_file(path: str | Path):
    with Path(path).open(encoding="utf-8") as f:
        return yaml.load(f, Loader=BoundedSafeLoader)

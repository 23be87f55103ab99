"""Strict JSON's nesting read from the text (swarm.infra.textfiles.text_depth) is the
nesting of the parsed document, strings holding brackets, quotes and backslashes of every
kind included; too deep a document is one error naming the file."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import pytest

from swarm.infra.textfiles import FileFormatError, depth, read_json, text_depth

TRICKY = ['[', ']', '{', '}', '"', '\\', '\\"', '\\\\', '"]', '\\\\"[', 'é[', '\u2028',
          '{"a": [1]}', '']


def _doc(rng: random.Random, room: int) -> Any:
    kind = rng.randrange(6 if room > 0 else 3)
    if kind == 0:
        return rng.choice(TRICKY) + rng.choice(TRICKY)
    if kind == 1:
        return rng.choice([0, -1.5, 1e300, True, False, None])
    if kind == 2:
        return rng.choice(TRICKY)
    if kind in (3, 4):
        return [_doc(rng, room - 1) for _ in range(rng.randrange(4))]
    return {rng.choice(TRICKY) + str(i): _doc(rng, room - 1) for i in range(rng.randrange(4))}


@pytest.mark.parametrize("ascii_only", [True, False])
def test_the_texts_nesting_is_the_documents(ascii_only: bool) -> None:
    rng = random.Random(7)
    for _ in range(2000):
        doc = _doc(rng, rng.randrange(9))
        for indent in (None, 1):
            text = json.dumps(doc, ensure_ascii=ascii_only, indent=indent)
            assert text_depth(text) == depth(doc), text


def test_a_document_nested_too_deeply_is_refused_naming_the_file(tmp_path: Path) -> None:
    f = tmp_path / "deep.json"
    f.write_text("[" * 65 + "]" * 65)
    with pytest.raises(FileFormatError, match=r"deep\.json: JSON nested 65 deep; at most 64"):
        read_json(f)
    f.write_text('{"s": "' + "[" * 500 + '", "t": ' + "[" * 63 + "]" * 63 + "}")
    assert depth(read_json(f)) == 64  # the brackets in a string are text, not nesting

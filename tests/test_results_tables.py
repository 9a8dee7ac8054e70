"""The README's result tables are copies of the blocks ``make results`` generates in
docs/results/ (experiments/results.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def results():
  spec = importlib.util.spec_from_file_location("results", ROOT / "experiments" / "results.py")
  mod = importlib.util.module_from_spec(spec)
  sys.modules["results"] = mod  # (dataclasses look their module up)
  spec.loader.exec_module(mod)
  return mod


def test_readme_tables_equal_their_generated_blocks(results):
  readme = results.blocks((ROOT / "README.md").read_text())
  assert readme, "the README has no generated result block"
  for name, body in readme.items():
    assert name in results.TABLES, f"README block {name!r}: no such table in results.py"
    doc = ROOT / results.TABLES[name].doc
    generated = results.blocks(doc.read_text())
    assert name in generated, f"{doc.name} has no block {name!r}"
    assert body == generated[name], (f"README block {name!r} differs from {doc.name}'s: run "
                                     f"python experiments/results.py --reuse --only {name}")
    assert body.startswith("_Made by `"), f"block {name!r} does not say what made it"


def test_every_table_has_its_block_in_its_file(results):
  for name, t in results.TABLES.items():
    assert name in results.blocks((ROOT / t.doc).read_text()), f"{t.doc}: no block {name!r}"


def test_replace_block_keeps_the_text_around_it(results):
  text = "intro\n<!-- results:x -->\nold\n<!-- /results:x -->\nafter\n"
  new = results.replace_block(text, "x", "new\n", "f.md")
  assert new == "intro\n<!-- results:x -->\nnew\n<!-- /results:x -->\nafter\n"
  assert results.blocks(new) == {"x": "new\n"}
  with pytest.raises(ValueError, match="f.md: no block <!-- results:y -->"):
    results.replace_block(text, "y", "z", "f.md")

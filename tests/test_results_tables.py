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


METRICS = ("HOTA", "MOTA", "IDF1", "sAMOTA", "frames/s")


def _typed_result_tables(text: str) -> list[str]:
  """The header rows of the Markdown tables outside the generated blocks that hold a metric
  (in the table, or in the line that introduces it: "MOTA / IDF1 / HOTA:")."""
  import re
  outside = re.sub(r"<!-- results:([\w-]+) -->.*?<!-- /results:\1 -->", "", text, flags=re.S)
  heads = []
  for table in re.finditer(r"((?:^[^|\n].*\n)?)(?:\n)?((?:^\|.*\n?)+)", outside, flags=re.M):
    intro, rows = table.group(1), table.group(2)
    if "|---" in rows and any(m in intro + rows for m in METRICS):
      heads.append(rows.splitlines()[0])
  return heads


def test_every_results_table_in_the_readme_is_generated():
  """A table of results in the README is a generated block (a typed one is made by no command)."""
  typed = _typed_result_tables((ROOT / "README.md").read_text())
  assert not typed, f"README tables of results outside a generated block: {typed}"
  # The rule can fail: a typed table of results is found.
  assert _typed_result_tables("x\n| tracker | HOTA |\n|---|---:|\n| a | 1 |\n") == [
      "| tracker | HOTA |"]
  assert _typed_result_tables("MOTA / HOTA:\n\n| tracker | PETS |\n|---|---|\n| a | 1 / 2 |\n") == [
      "| tracker | PETS |"]
  assert _typed_result_tables("| key | use |\n|---|---|\n| a | b |\n") == []

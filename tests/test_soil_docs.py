"""The soil-file examples of docs/soils.md load, and give the numbers they state (in SI)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gaitbounce.model.soils import load_soils

DOC = Path(__file__).resolve().parents[1] / "docs" / "soils.md"


@pytest.mark.parametrize("kind", ["toml", "csv"])
def test_the_documented_soil_file_examples_load_with_their_stated_values(tmp_path, kind):
    blocks = re.findall(rf"```{kind}\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) == 1
    path = tmp_path / f"my_soils.{kind}"
    path.write_text(blocks[0], encoding="utf-8")
    library = load_soils(path)
    soil = next(s for s in library.values() if s.name == "Garden loam")
    assert soil.n == 0.9
    assert soil.k_c == pytest.approx(20.0e3)  # kN/m^(n+1) -> N/m^(n+1)
    assert soil.k_phi == pytest.approx(1500.0e3)

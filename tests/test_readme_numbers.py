"""The README's figures are what ``python -m docs.numbers`` measured, and the simulated ones still hold.

``docs/numbers.json`` holds the figures the script measured; the README's
generated blocks must be their rendering.  The simulated figures are
deterministic (seed 0), so the sections below are measured again here and
compared with the README within the rounding it shows (the rendered text must
be equal).  The speed figures depend on the machine: only their rendering is
checked.
"""

from __future__ import annotations

import json

import pytest

from docs import numbers

#: sections re-measured by the default suite (the rest: `-m slow`)
FAST = ("square", "transient", "circle", "rest", "faults", "check")
SLOW = ("plant", "calibrate")


def _recorded() -> dict:
    return json.loads(numbers.DATA.read_text())


def test_every_block_of_the_readme_is_generated_and_current():
    text = numbers.README.read_text()
    data = _recorded()
    blocks = numbers.blocks(text)
    assert set(blocks) == {*FAST, *SLOW, "speed"}, sorted(blocks)
    for name, body in blocks.items():
        assert body == numbers.render(name, data), f"README block {name!r} is not docs/numbers.json's rendering"


@pytest.mark.parametrize("name", [*FAST, *(pytest.param(n, marks=pytest.mark.slow) for n in SLOW)])
def test_simulated_figures_hold(name, tmp_path):
    measured = {name: numbers.SECTIONS[name](tmp_path)}
    assert numbers.render(name, measured) == numbers.render(name, _recorded())

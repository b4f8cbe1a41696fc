"""The shipped default gains are exactly what the command cited beside them prints (issue 15): the tune is
seeded (``--seed 1`` by default) and deterministic, so the provenance in control/gains.py can be checked."""

from __future__ import annotations

import pytest

from spero_onboard.analysis.tune import format_gains
from spero_onboard.cli import main
from spero_onboard.control import gains

pytestmark = [pytest.mark.unit, pytest.mark.slow]


@pytest.mark.parametrize("name", sorted(gains.DEFAULT_COMMANDS))
def test_each_default_is_what_its_command_prints(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    args = gains.DEFAULT_COMMANDS[name]
    assert main(["gains", "tune", *args, "--no-progress"]) == 0
    out = capsys.readouterr().out
    (line,) = [x for x in out.splitlines() if x.startswith("gains: ")]
    assert line == "gains: " + format_gains(getattr(gains, name)), f"spero-onboard gains tune {' '.join(args)}"
    # and the J the comment in gains.py cites
    (j_line,) = [x for x in out.splitlines() if x.startswith("J ")]
    cited = gains_source_j(name)
    assert j_line.split()[1] == cited


def gains_source_j(name: str) -> str:
    """The J cited on the comment line just above ``name = ...`` in control/gains.py."""
    import inspect

    lines = inspect.getsource(gains).splitlines()
    (i,) = [k for k, x in enumerate(lines) if x.startswith(f"{name} = ")]
    comment = lines[i - 1]
    assert "spero-onboard gains tune" in comment, comment
    assert "-> J " in comment, comment
    return comment.split("-> J ")[1].split()[0]

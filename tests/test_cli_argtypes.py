"""The command line's number types: ranges, open bounds, non-finite values, messages."""

from __future__ import annotations

import argparse
import math

import pytest

from mavplan.cli import main
from mavplan.cli.argtypes import FINITE, SEED, number, whole


def test_whole_checks_type_and_both_ends():
    runs = whole(1, 10)
    assert runs("1") == 1 and runs("10") == 10
    for bad, message in (("0", "must be 1..10, got 0"), ("11", "must be 1..10, got 11"),
                         ("2.5", "expected a whole number, got '2.5'")):
        with pytest.raises(argparse.ArgumentTypeError, match=f"^{message}$"):
            runs(bad)
    assert SEED(str(2**63 - 1)) == 2**63 - 1
    with pytest.raises(argparse.ArgumentTypeError):
        SEED(str(2**63))


def test_number_open_lower_bound_unit_and_non_finite():
    seconds = number(0.0, 60.0, lo_open=True, unit="s")
    assert seconds("60") == 60.0 and seconds("1e-9") == 1e-9
    for bad in ("0", "60.5", "nan", "inf"):
        with pytest.raises(argparse.ArgumentTypeError, match=rf"^must be in \(0, 60\] s, got {bad}$"):
            seconds(bad)
    assert FINITE("-3.5") == -3.5
    for bad in ("nan", "-inf"):
        with pytest.raises(argparse.ArgumentTypeError, match="^must be finite"):
            FINITE(bad)
    assert math.isclose(number(1.0, 5.0)("5"), 5.0)


@pytest.mark.parametrize("argv, message", [
    (["verify", "m.waypoints", "--runs", "0"], "argument --runs: must be 1..10000000, got 0"),
    (["plan", "s.yaml", "--seed", "-1"], "argument --seed: must be 0..9223372036854775807, got -1"),
    (["upload", "m.waypoints", "--target-system", "256"], "argument --target-system: must be 1..255, got 256"),
    (["fly", "--timeout-s", "0"], "argument --timeout-s: must be in (0, 86400] s, got 0"),
])
def test_bad_numbers_exit_2_with_one_line(capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].endswith(message)

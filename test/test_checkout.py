"""The scripts find their checkout from CRANE_ROOT, and refuse to guess without it."""

import pytest

from crane_control.tools.checkout import ROOT, checkout_root

from helpers import ROOT as TEST_ROOT


def test_crane_root_names_this_checkout():
    assert ROOT == TEST_ROOT
    assert checkout_root({"CRANE_ROOT": str(TEST_ROOT)}) == TEST_ROOT


def test_an_unset_crane_root_stops_with_the_reason_and_status_2(capsys):
    with pytest.raises(SystemExit) as e:
        checkout_root({})
    assert e.value.code == 2
    assert "CRANE_ROOT is not set" in capsys.readouterr().err


def test_a_crane_root_that_is_not_a_checkout_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        checkout_root({"CRANE_ROOT": str(tmp_path)})
    assert e.value.code == 2
    assert "is not a checkout" in capsys.readouterr().err

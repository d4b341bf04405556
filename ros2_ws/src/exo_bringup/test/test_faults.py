# SPDX-License-Identifier: Apache-2.0
"""The fault campaign (``./exo faults``, issue 13 item 7) at 100 Hz on the real multi-process
real-time graph: in every class no sample beyond the limits and the expected fault raised.

Reaction times are reported (``./exo faults``), not asserted: they depend on the machine.
"""

from __future__ import annotations

import pathlib

import pytest

pytest.importorskip('rclpy')

from exo_bringup import faults  # noqa: E402

pytestmark = pytest.mark.timeout(600)


def test_campaign_at_100_hz(tmp_path: pathlib.Path) -> None:
    results = faults.campaign(100.0, workdir=tmp_path)
    table = faults._table(100.0, results)  # the whole campaign in every failure message
    print(table)
    assert [r.name for r in results] == list(faults.CLASSES), table
    for r in results:
        assert r.beyond_limits == 0, (r.name, table)
        assert r.raised, (r.name, r.note, table)
        if r.expected:  # the motor stream was observed throughout
            assert r.samples > 0, (r.name, table)
            assert r.reaction_ms is not None and r.reaction_ms >= 0.0, (r.name, table)


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        faults.main(['--rate-hz', '250'])
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        faults.main(['--classes', 'sensor_dropout,bogus'])
    assert info.value.code == 2
    assert "unknown classes ['bogus']" in capsys.readouterr().err

"""preview_from: predictions from the full record on (today's default) or, the paper's, only
once the mission starts; the same predictions either way once both predict, the record filled
the same way, and the scenario's warm-up reaching the DSWP as its mission start."""
import numpy as np
import pytest

from components.dswp import DSWP
from components.dswp.predictor import PREVIEW_FROM

from . import seas
from .seas import DT, on_bin_sea

T_M, BUOY = 4.0, 48.0
START = 6.0     # the mission starts 2 s after the record is full


def make(**kw):
    return DSWP(**{"record_length": T_M, "f_min": 0.25, "f_max": 1.0, "N": 5, "buoy_x": BUOY,
                   "mission_start": START, **kw})


def test_mission_preview_is_zero_before_the_start_and_the_records_preview_from_it_on():
    sea = on_bin_sea(T_M, f_lo=0.25, f_hi=1.0, Tp=2.0)
    record, mission = make(), make(preview_from="mission")
    assert record.preview_from == "record" and PREVIEW_FROM == ("record", "mission")
    seen_valid_before = False
    for k in range(int(round(9.0 / DT))):
        t = k * DT
        given = seas.inputs(sea, t, buoy_x=BUOY)
        a, b = record.output(t, given), mission.output(t, given)
        assert a["record_fill"][0] == b["record_fill"][0]
        if t < START - 1e-9:
            seen_valid_before |= a["preview_valid"][0] == 1.0
            for name in a:
                if name != "record_fill":
                    assert not np.any(b[name]), (name, t)
        else:
            for name in a:      # the same record and estimate: the same numbers, bit for bit
                np.testing.assert_array_equal(b[name], a[name], err_msg=f"{name} at t = {t}")
            assert b["preview_valid"][0] == 1.0
        record.advance(t, DT, given)
        mission.advance(t, DT, given)
    assert seen_valid_before        # "record" predicts during the warm-up, "mission" does not


def test_preview_from_is_checked():
    with pytest.raises(ValueError, match=r"preview_from must be one of \('record', 'mission'\)"):
        make(preview_from="warmup")
    with pytest.raises(ValueError, match="mission_start"):
        make(mission_start=-1.0)


def test_the_scenario_warmup_is_the_dswps_mission_start():
    from orchestrator import scenario as sc
    s = sc.loads('[experiment]\nstop = 20.0\nwarmup = 12.5\n[fmus.p]\nfmu = "DSWP"\n'
                 'parameters = { preview_from = "mission" }\n')
    values = sc.resolve_parameters(s, "p", {"mission_start": "Real", "preview_from": "String", "dt": "Real"},
                                   "DSWP")
    assert values == {"mission_start": 12.5, "preview_from": "mission", "dt": 0.1}

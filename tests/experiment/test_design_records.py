import json
import math

import numpy as np
import pytest

from core.atomic import write_json
from core.trial_schema import NAMES
from experiment.design import TrialSpec, make_trials, session_seed
from experiment.layout import make_layout, pixels_per_degree
from experiment.look import LOOK
from experiment.record_errors import RecordError
from experiment.records import TrialLog, finished_trials, validate_label
from stimuli.protocol import Display, Monitor

WALKERS = [f"w{i:02d}" for i in range(12)]


def trials(seed=1, **kw):
    args = dict(targets=WALKERS[:3], walkers=WALKERS, levels=[-4.0, 0.0, 4.0], repetitions=2, practice=2,
                distractors=5, break_every=6, seed=seed)
    args.update(kw)
    return make_trials(**args)


def test_every_target_level_repetition_once():
    t = trials()
    main = [x for x in t if not x.practice]
    assert len(t) == 2 + 3 * 3 * 2 and [x.trial for x in t] == list(range(1, len(t) + 1))
    assert sorted((x.target, x.m) for x in main) == sorted((w, m) for w in WALKERS[:3] for m in (-4.0, 0.0, 4.0)
                                                          for _ in range(2))
    for x in t:
        assert x.target not in x.distractors and len(set(x.distractors)) == 5
        assert x.positions[x.target_position] == x.target and sorted(x.positions) == sorted((x.target,) + x.distractors)
        assert all(0 <= p < 1 for p in x.phases)
    assert [x.block for x in main] == [1] * 6 + [2] * 6 + [3] * 6
    assert all(x.block == 0 for x in t if x.practice)


def test_order_is_rebuilt_from_subject_and_session():
    a = session_seed("03", "1", "paper")
    assert a == session_seed("03", "1", "paper") and a != session_seed("03", "2", "paper")
    assert trials(seed=a) == trials(seed=a)
    assert [x.target for x in trials(seed=a)] != [x.target for x in trials(seed=a + 1)] or \
           [x.positions for x in trials(seed=a)] != [x.positions for x in trials(seed=a + 1)]
    spec = trials(seed=a)[4]
    assert TrialSpec.from_dict(json.loads(json.dumps(spec.as_dict()))) == spec


@pytest.mark.parametrize("label", ["03", "A7", "pilot2"])
def test_valid_labels(label):
    assert validate_label("subject", label) == label


@pytest.mark.parametrize("label", ["", "03-a", "sub 3", "ß", "3_1", "01\n", "1" * 65])
def test_invalid_labels(label):
    with pytest.raises(RecordError, match="letters and digits"):
        validate_label("subject", label)


def row(k):
    r = {c: 0 for c in NAMES}
    r.update(trial=k, clicks=[[0.5, 1]], rt=None, correct=True)
    return r


def test_log_appends_durably_and_survives_a_cut_row(tmp_path):
    path = tmp_path / "s.tsv"
    log = TrialLog(path)
    for k in (1, 2, 3):
        log.append(row(k))
    log.close()
    text = path.read_text()
    assert text.count("\n") == 4 and "\tn/a\t" in text and "[[0.5,1]]" in text
    with open(path, "a") as f:
        f.write("01\t1\t4\tpartial")  # a crash in the middle of writing trial 4
    assert finished_trials(path) == [1, 2, 3]
    log = TrialLog(path)  # reopening drops the cut row
    log.append(row(4))
    log.close()
    assert finished_trials(path) == [1, 2, 3, 4]


def test_a_writer_cannot_add_a_column_the_schema_lacks(tmp_path):
    log = TrialLog(tmp_path / "s.tsv")
    with pytest.raises(RecordError, match="not in the record schema"):
        log.append({**row(1), "mood": "happy"})
    with pytest.raises(RecordError, match="row lacks speed"):
        log.append({k: v for k, v in row(1).items() if k != "speed"})
    log.close()


def test_sidecar_is_replaced_atomically(tmp_path):
    path = tmp_path / "s.json"
    write_json(path, {"a": 1})
    write_json(path, {"a": 2})
    assert json.loads(path.read_text()) == {"a": 2}
    assert not (tmp_path / "s.json.tmp").exists()


def test_degrees_to_pixels():
    # known answers: at 180/pi = 57.296 cm one degree is 1 cm wide (to 2.5e-5), so a 1920-px screen
    # 53 cm wide has 1920 / 53 px per degree; and the pixels of one degree, seen from the viewing
    # distance, subtend exactly one degree (atan, not the formula); ten such degrees 9.975 (tangent growth)
    assert pixels_per_degree(180 / math.pi, 53, 1920) == pytest.approx(1920 / 53, rel=3e-5)
    for d, width_cm, px in ((57, 53, 1920), (80, 60, 2560), (40, 34.5, 1366)):
        cm_per_px = width_cm / px
        ppd = pixels_per_degree(d, width_cm, px)
        assert math.degrees(2 * math.atan(0.5 * ppd * cm_per_px / d)) == pytest.approx(1.0, abs=1e-9)
        assert math.degrees(2 * math.atan(5 * ppd * cm_per_px / d)) == pytest.approx(9.975, abs=0.002)
    lay = make_layout(Display(), Monitor(), 6, (1920, 1080), screen_width_px=1920)
    assert lay.scale == 1.0
    assert lay.cell[0] == pytest.approx(8 * lay.ppd)
    inset = LOOK["box_line_px"] / 2
    for k, (x, y) in enumerate(lay.centres):
        assert lay.hit(x, y) == k
        edge = np.array(lay.cell) / 2 - inset - 1e-6  # the box's edge is its own
        assert lay.hit(x + edge[0], y - edge[1]) == k
    assert lay.hit(5, 5) is None
    # between two boxes (their shared cell edge, and the gap either side of it): no figure's
    middle = (lay.centres[0] + lay.centres[1]) / 2
    assert [lay.hit(middle[0] + dx, middle[1]) for dx in (-0.9 * inset, 0.0, 0.9 * inset)] == [None] * 3
    assert lay.hit(*(lay.centres[0] + lay.centres[3]) / 2) is None  # a row below
    small = make_layout(Display(), Monitor(), 6, (640, 360), screen_width_px=1920)
    assert small.scale < 1 and small.centres[:, 0].max() + small.cell[0] / 2 <= 640


def test_each_trial_carries_the_level_its_target_achieved(demo_set, demo_protocol):
    """The trial list takes each target's achieved level from the set's manifest, and the row writes
    it (achieved_m); a plan of an earlier version, without it, reads as None."""
    from core.trial_schema import trial_row
    from experiment.design import session_design
    _, trials = session_design(demo_protocol, demo_set, "01", "1")
    got = {(e["walker"], e["m"]): e["achieved"]["m"] for e in demo_set.manifest["stimuli"] if e["m"] is not None
           and e.get("achieved")}
    for t in trials:
        assert t.achieved_m == pytest.approx(got[(t.target, t.m)])
    assert any(abs(t.achieved_m - t.m) > 0.01 for t in trials if t.m > 0)  # the limits held some back
    row = trial_row(trials[0], rt=1.0, correct=True, clicks=[[1.0, trials[0].target_position]], onset_time=0.0,
                    speed=1.0, dropped_frames=0, max_frame_interval_ms=16.7, timed_out=False, click_clock="poll",
                    frame_timing="clock", simulated=False)
    assert row["achieved_m"] == trials[0].achieved_m
    old = trials[0].as_dict()
    del old["achieved_m"]
    assert TrialSpec.from_dict(old).achieved_m is None

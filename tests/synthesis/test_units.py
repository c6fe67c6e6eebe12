"""A take's length unit, children's included: found from the walker's height where only one unit
gives a person (0.9-2.2 m), refused naming the candidates where two do, and given per rig in a
pooled folder (a table of take-name patterns, `--unit 'child_*=in'`)."""
import numpy as np
import pytest

from synthesis import GaitSpace, Pose
from synthesis.figure import to_figure
from synthesis.joint_map import CaptureError
from synthesis.units import UNITS, parse_units, unit_for
from tests.synthesis.test_figure import scaled


def _height_cm(motion) -> float:
    return to_figure(Pose.from_motion(motion), unit="cm")[1].height_cm


def child(motion, height_cm: float, unit: str, name: str):
    """A walker scaled to a child's height, written in `unit`."""
    m = scaled(motion, height_cm / _height_cm(motion) / UNITS[unit])
    return m.__class__(m.skeleton, m.channels, m.fps, name)


def test_a_child_in_cm_is_read_as_a_child(demo):
    _, capture = to_figure(Pose.from_motion(child(demo[0], 118.0, "cm", "child_a")))
    assert capture.unit == "cm" and capture.height_cm == pytest.approx(118.0, abs=0.5)


@pytest.mark.parametrize("height,unit", [(140.0, "in"), (92.0, "m"), (100.0, "mm")])
def test_a_child_in_another_unit_is_found(demo, height, unit):
    _, capture = to_figure(Pose.from_motion(child(demo[1], height, unit, "child_b")))
    assert capture.unit == unit and capture.height_cm == pytest.approx(height, abs=0.5)


def test_a_child_under_a_metre_in_inches_is_never_read_as_an_adult(demo):
    """37.4 file units are 0.95 m in inches or 2.11 m in CMU's unit: refused, naming both and the option."""
    take = child(demo[2], 95.0, "in", "child_c")
    with pytest.raises(CaptureError) as err:
        to_figure(Pose.from_motion(take))
    text = str(err.value)
    assert "child_c" in text and "0.95 m in in" in text and "2.11 m in cmu" in text and "--unit" in text
    _, capture = to_figure(Pose.from_motion(take), unit=unit_for("child_c", {"child_*": "in"}))
    assert capture.unit == "in" and capture.height_cm == pytest.approx(95.0, abs=0.5)


def test_one_rigs_unit_given_in_a_pooled_sample(demo):
    """The children's takes given their unit by name, the others' found: all fitted, each at its height."""
    kids = [child(demo[k], h, "in", f"child_{k}") for k, h in ((3, 95.0), (4, 98.0))]
    space = GaitSpace(unit={"child_*": "in"}).fit(list(demo[5:15]) + kids)
    assert {k.name for k in kids} <= set(space.names_) and not space.skipped_
    for k, h in zip(kids, (95.0, 98.0)):
        c = space.captures_[k.name]
        assert c.unit == "in" and c.height_cm == pytest.approx(h, abs=0.5)
    assert {space.captures_[m.name].unit for m in demo[5:15]} == {"cm"}
    with pytest.raises(CaptureError, match="cannot be told"):
        GaitSpace().fit(list(demo[5:15]) + kids)


def test_unit_options():
    assert parse_units(["in"]) == "in"
    assert parse_units(["child_*=in", "lab-b*=mm"]) == {"child_*": "in", "lab-b*": "mm"}
    assert unit_for("lab-b_07", {"child_*": "in", "lab-b*": "mm"}) == "mm"
    assert unit_for("shared_01", {"child_*": "in"}) == "auto"
    for bad in (["feet"], ["child_*=furlong"], ["in", "child_*=mm"]):
        with pytest.raises(ValueError, match="--unit"):
            parse_units(bad)
    assert np.isclose(UNITS["cmu"], 2.54 / 0.45)

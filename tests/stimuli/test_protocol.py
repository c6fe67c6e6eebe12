from pathlib import Path

import pytest

from stimuli.protocol import ProtocolError, load_protocol

ROOT = Path(__file__).resolve().parents[2]
DEMO = (ROOT / "protocols" / "demo.toml").read_text()


def write(tmp_path, text):
    path = tmp_path / "p.toml"
    path.write_text(text)
    return path


def error(tmp_path, text) -> str:
    path = write(tmp_path, text)
    with pytest.raises(ProtocolError) as info:
        load_protocol(path)
    message = str(info.value)
    assert str(path) in message
    return message


def test_shipped_protocols_load():
    paper = load_protocol(ROOT / "protocols" / "paper.toml")
    assert paper.stimuli.levels == [float(m) for m in range(-4, 5)]
    assert paper.figures == 6 and paper.trial.response == "until_correct"
    assert paper.trial.search_timeout_s == 0
    demo = load_protocol(ROOT / "protocols" / "demo.toml")
    assert len(demo.sha256) == 64


def test_every_key_is_documented():
    readme = (ROOT / "protocols" / "README.md").read_text()
    from stimuli.protocol import Protocol
    for section, model in Protocol.model_fields.items():
        if section in ("path", "sha256"):
            continue
        for key in model.annotation.model_fields:
            assert f"`{key}`" in readme, f"{section}.{key} is not in protocols/README.md"


def test_unknown_key(tmp_path):
    msg = error(tmp_path, DEMO.replace("[trial]", "[trial]\nfixaton_s = 1"))
    assert "trial.fixaton_s: unknown key" in msg


def test_unknown_section(tmp_path):
    assert "audio: unknown key" in error(tmp_path, DEMO + "\n[audio]\nvolume = 1\n")


def test_wrong_type(tmp_path):
    msg = error(tmp_path, DEMO.replace("feedback = true", 'feedback = "yes"'))
    assert "trial.feedback: expected a valid boolean" in msg and "'yes'" in msg


def test_value_out_of_range(tmp_path):
    assert "display_rate: expected greater than or equal to 24" in error(
        tmp_path, DEMO.replace("display_rate = 60", "display_rate = 5"))


def test_level_out_of_range(tmp_path):
    assert "stimuli.levels: each level m must lie in [-4, 12], got 20" in error(
        tmp_path, DEMO.replace("levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", "levels = [-4, 20]"))


def test_bad_choice(tmp_path):
    msg = error(tmp_path, DEMO.replace('response = "until_correct"', 'response = "first"'))
    assert "trial.response: expected 'until_correct' or 'single_choice'" in msg


def test_missing_required_key(tmp_path):
    assert "stimuli.levels: required key is missing" in error(tmp_path,
        DEMO.replace("levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", ""))


def test_layout_must_fit_the_figures(tmp_path):
    assert "columns = 4 does not divide the 6 figures" in error(
        tmp_path, DEMO.replace("columns = 3", "columns = 4"))


def test_not_toml(tmp_path):
    assert "not valid TOML" in error(tmp_path, DEMO + "\n[[[")


def test_missing_file(tmp_path):
    with pytest.raises(ProtocolError, match="cannot read"):
        load_protocol(tmp_path / "none.toml")


def test_levels_must_include_0_and_differ_in_six_digits(tmp_path):
    """Distractors are shown at m = 0 (a protocol without it used to build and then stop every run
    with a KeyError); each level names a stimulus file with six significant digits."""
    for levels, word in (("[-4, -2, 2, 4]", "must include 0"), ("[0, 1.0000001, 1.0000002]", "six significant digits")):
        with pytest.raises(ProtocolError, match=f"stimuli.levels: .*{word}"):
            load_protocol(write(tmp_path, DEMO.replace("levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]",
                                                       f"levels = {levels}")))


def test_a_joint_map_unit_and_up_axis_are_checked_where_they_are_written(tmp_path):
    ok = load_protocol(write(tmp_path, DEMO.replace("[stimuli]", '[stimuli]\nunit = "mm"\nup = "z"\n'
                                                    'joint_map = { Hips = "pelvis", Neck = "-" }', 1)))
    assert ok.stimuli.joint_map == {"Hips": "pelvis", "Neck": "-"} and ok.stimuli.unit == "mm"
    assert "'Knee_L' is not a role" in error(tmp_path, DEMO.replace("[stimuli]",
                                                                    '[stimuli]\njoint_map = { Knee_L = "k" }', 1))
    assert "Head cannot be missing" in error(tmp_path, DEMO.replace("[stimuli]",
                                                                    '[stimuli]\njoint_map = { Head = "-" }', 1))
    assert "stimuli.unit" in error(tmp_path, DEMO.replace("[stimuli]", '[stimuli]\nunit = "furlong"', 1))


@pytest.mark.parametrize("colour, ok", [("[0.5, 0.5, 0.5]", False), ("[0.55, 0.5, 0.5]", False), ("[0, 0, 0]", True),
                                        ("[1, 1, 1]", True)])
def test_figures_the_colour_of_the_background_are_refused(tmp_path, colour, ok):
    text = DEMO.replace("[display]", f"[display]\nfigure_colour = {colour}\nboxes = false", 1)
    if ok:
        assert load_protocol(write(tmp_path, text)).display.figure_colour == [float(c) for c in colour[1:-1].split(",")]
    else:
        msg = error(tmp_path, text)
        assert "display.figure_colour" in msg and "luminance contrast ratio of 1.0" in msg and "at least 1.5" in msg


def test_the_papers_protocol_names_the_real_walks_and_reads_them_from_the_cache(real_data, tmp_path, monkeypatch,
                                                                               capsys):
    """Issue 44: the paper's design on the 175 real walks by default (the downloader's, fetched once and
    cached, its licence named); the demo protocol stays on the built-in walkers (no network)."""
    from stimuli import walks_from_dataset
    paper = load_protocol(ROOT / "protocols" / "paper.toml")
    assert paper.stimuli.dataset == "bandai-namco"
    assert load_protocol(ROOT / "protocols" / "demo.toml").stimuli.dataset == "demo"
    (tmp_path / "bandai-namco").symlink_to(real_data)  # the cache as a first download leaves it
    monkeypatch.setenv("GAIT_EXAGGERATION_CACHE", str(tmp_path))
    monkeypatch.setenv("GAIT_EXAGGERATION_DATA_URL", "http://127.0.0.1:9/")  # no download: every file is there
    walks = walks_from_dataset(paper.stimuli.dataset, paper)
    assert len(walks.motions) == 175 and walks.label == "bandai-namco"
    assert "CC BY-NC 4.0" in capsys.readouterr().err

import json

from synthesis import read_bvh
from synthesis.cli import main


def test_exaggerate_writes_bvh_and_summary(tmp_path, capsys):
    assert main(["--walkers", "demo_03", "--m", "-4", "0", "4", "--out", str(tmp_path)]) == 0
    files = sorted(p.name for p in tmp_path.glob("*.bvh"))
    assert files == ["demo_03_m+0.bvh", "demo_03_m+4.bvh", "demo_03_m-4.bvh"]
    assert read_bvh(tmp_path / "demo_03_m+4.bvh").n_frames > 30
    summary = json.loads((tmp_path / "space.json").read_text())
    assert len(summary["walks"]) == 26 and summary["stride_fit"]["r2"] > 0
    assert "wrote 3 BVH files" in capsys.readouterr().out


def test_unknown_walker_is_an_error(tmp_path, capsys):
    assert main(["--walkers", "nobody", "--out", str(tmp_path)]) == 2
    assert "no walk named nobody" in capsys.readouterr().err


def test_folder_of_bvh(real_data, tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    for p in sorted(real_data.glob("*normal_00*.bvh"))[:6]:
        (src / p.name).write_bytes(p.read_bytes())
    assert main(["--motions", str(src), "--m", "2", "--out", str(tmp_path / "out")]) == 0
    assert len(list((tmp_path / "out").glob("*.bvh"))) == 6

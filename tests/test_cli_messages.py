"""The ``dpf-gym`` commands refuse what they cannot honour, naming it (exit 2), instead of
ignoring an option or writing something unusable."""

from __future__ import annotations

import pytest

from dpf_gym.cli import main
from dpf_gym.maps.bundled import movingai_scen_path, resolve_movingai_map


def test_render_refuses_two_worlds_at_once(tmp_path, capsys):
    out = tmp_path / "x.gif"
    args = ["render", "--env", "Static300x150-v0", "--scenario", "dynamic_600x600"]
    assert main([*args, "--out", str(out)]) == 2
    assert "name two worlds" in capsys.readouterr().err
    assert not out.exists()


def test_render_refuses_frames_a_gif_cannot_time(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["render", "--out", str(tmp_path / "x.gif"), "--fps", "1000"])
    assert stop.value.code == 2
    assert "at most 50 frames per second" in capsys.readouterr().err


def test_movingai_names_the_other_map_before_checking_cells(capsys):
    room = resolve_movingai_map("room-32-32-4")
    other = movingai_scen_path("random-32-32-10")
    assert main(["movingai", str(room), str(other)]) == 2
    err = capsys.readouterr().err
    assert "was written for map 'random-32-32-10.map'" in err, err

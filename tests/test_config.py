"""One declaration per parameter: its check, its TOML key, its CLI flag and its help text."""
import json
import math
from pathlib import Path

import pytest

from pairgrasp.app.cli import build_parser, params_from_args
from pairgrasp.config import (CollisionParams, GripperParams, PlanParams, RecognitionParams,
                              SceneParams, ScoreParams, declared, dump_toml, flag_name,
                              load_params, params_from_dict)
from pairgrasp.errors import InvalidParameter

DEFAULTS = PlanParams()


def _get(params, group, name):
    return getattr(getattr(params, group) if group else params, name)


def _other_value(group, name, md, default):
    """A valid non-default value of a parameter, as (flag arguments, expected field value)."""
    flag = flag_name(name, md)
    kind = md["kind"]
    if kind == "bool":
        return ([flag.replace("--", "--no-", 1)] if default else [flag]), not default
    if kind == "int":
        v = (default or 1) + 1
        return [flag, str(v)], v
    if kind == "float":
        v = 0.5 * default if default else (md["low"] or 0.0) + 0.004
        return [flag, repr(v)], v
    if kind == "str":
        if (group, name) == ("gripper", "name"):
            return [flag, "franka"], "franka"
        if not md["choices"]:                  # a free name (the finger joint's)
            return [flag, "my_joint"], "my_joint"
        v = next(c for c in md["choices"] if c != default)
        return [flag, v], v
    values = {"box": (-1.0, -1.0, -1.0, 1.0, 1.0, 1.0), "point": (0.0, 0.1, 0.2),
              "transform": (0.0, 0.0, 0.15, 0.0, 0.0, 0.5)}.get(kind)
    if values is None:
        values = (-0.01,) if name == "shallow_fallback" else (0.01, 0.0)
    return [flag + "=" + ",".join(repr(v) for v in values)], values   # "=": a leading minus


@pytest.mark.parametrize("group,name,md", declared(), ids=[f"{g}.{n}" for g, n, _ in declared()])
def test_every_parameter_has_a_flag_that_sets_it(group, name, md):
    default = _get(DEFAULTS, group, name)
    argv, want = _other_value(group, name, md, default)
    args = build_parser().parse_args(["plan", "x.ply", *argv])
    got = _get(params_from_args(args), group, name)
    assert got == pytest.approx(want) if isinstance(want, (float, tuple)) else got == want
    assert got != default


def test_help_shows_each_flag_with_its_default_and_unit(capsys):
    """plan --help-all: every flag with its default and unit; plan --help: the common ones
    (the gripper's, the basics) and a pointer to --help-all, in under half the lines."""
    from pairgrasp.app.cli import main

    with pytest.raises(SystemExit):
        main(["plan", "--help-all"])
    full = capsys.readouterr().out
    text = " ".join(full.split())
    for group, name, md in declared():
        assert flag_name(name, md) in text, name
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    brief = capsys.readouterr().out
    assert len(brief.splitlines()) < len(full.splitlines()) / 2
    for flag in ("--max-opening", "--finger-length", "--strategy", "--top-k", "--no-collision"):
        assert flag in brief
    assert "--plane-iterations" not in brief and "--plane-iterations" in full
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "--help-all" in capsys.readouterr().out
    assert "the gripper's maximum opening u (default 0.085 m)" in text
    assert "--no-collision" in text and "--prefer-top-down" in text and "--model-voxel-size" in text


def test_dump_loads_back_to_the_defaults(tmp_path):
    path = tmp_path / "all.toml"
    path.write_text(dump_toml())
    assert load_params(path) == DEFAULTS
    changed = DEFAULTS.replace(gripper={"name": "franka"}, scoring={"friction": 0.5}, top_k=3)
    path.write_text(dump_toml(changed))
    assert load_params(path) == changed


def test_shipped_example_config_is_the_dump():
    example = Path(__file__).resolve().parent.parent / "docs" / "example-config.toml"
    assert example.read_text() == dump_toml()


def test_weights_must_not_both_be_zero():
    with pytest.raises(InvalidParameter, match="must not both be 0"):
        ScoreParams(weight_angle=0, weight_centroid=0)


@pytest.mark.parametrize("data,match", [
    ({"collision": {"enabled": "no"}}, "enabled must be true or false"),
    ({"collision": {"tilts": [math.nan]}}, r"tilts must be in"),
    ({"collision": "off"}, "collision must be a table"),
    ({"gripper": 5}, "gripper must be a table"),
    ({"scene": {"seed": -1}}, r"seed must be in \[0, 4294967295\]"),
    ({"scene": {"seed": "x"}}, "seed must be an integer"),
    ({"scene": {"target_point": [math.nan, 0, 0]}}, "target_point must be in"),
    ({"gripper": {"max_opening": 1e155}}, r"max_opening must be in \(0.0, 10.0\]"),
    ({"scoring": {"strategy": "best"}}, "strategy must be one of combined, angle, centroid"),
    ({"normals": {"k": True}}, "k must be an integer"),
    ({"top_k": 0}, r"top_k must be in \[1"),
    ({"nope": 1}, "unknown parameter 'nope'"),
])
def test_bad_values_are_named(data, match):
    with pytest.raises(InvalidParameter, match=match):
        params_from_dict(data)


def test_ints_become_floats_and_lists_tuples():
    p = params_from_dict({"gripper": {"max_opening": 1}, "collision": {"tilts": [0, 1]}})
    assert isinstance(p.gripper.max_opening, float) and p.collision.tilts == (0.0, 1.0)


def test_old_boundary_plane_key_still_reads():
    assert params_from_dict({"boundary": {"plane": "principal"}}).boundary.outline_plane == "principal"


def test_gripper_by_name_starts_from_the_preset():
    p = params_from_dict({"gripper": {"name": "franka", "min_width": 0.01}})
    assert p.gripper == GripperParams.preset("franka", min_width=0.01)
    # a hand of one's own is never silently a preset's sizes (test below)
    with pytest.raises(InvalidParameter, match="missing: max_opening, finger_length"):
        params_from_dict({"gripper": {"name": "my-hand", "tip_depth": 0.02}})


def test_recognition_group_and_scene_checks():
    assert RecognitionParams().voxel_size == 0.005 and PlanParams().recognition.recheck == 10
    with pytest.raises(InvalidParameter, match="target = point needs target_point"):
        SceneParams(target="point")
    with pytest.raises(InvalidParameter, match="min < max"):
        SceneParams(workspace=(0, 0, 0, 0, 1, 1))
    with pytest.raises(InvalidParameter, match="depth_offsets must be a list of at least one"):
        CollisionParams(depth_offsets=())


def test_config_dump_command(capsys):
    from pairgrasp.app.cli import main

    assert main(["config", "--dump"]) == 0
    assert capsys.readouterr().out == dump_toml()


def test_a_hand_of_ones_own_must_be_described_whole(tmp_path):
    """A [gripper] that is not a preset gives every size of its geometry: one left out is named
    in the error, not silently taken from the 2F-85."""
    from pairgrasp.config import HAND_GEOMETRY, PRESETS

    partial = tmp_path / "mine.toml"
    partial.write_text('[gripper]\nname = "mine"\nmax_opening = 0.1\n')
    with pytest.raises(InvalidParameter, match="gripper 'mine' is not a preset.*missing: "
                                               "finger_length, finger_width"):
        load_params(partial)
    whole = dict(PRESETS["robotiq-2f85"], max_opening=0.1, finger_length=0.05)
    full = tmp_path / "full.toml"
    full.write_text('[gripper]\nname = "mine"\n' + "".join(f"{k} = {whole[k]}\n"
                                                           for k in HAND_GEOMETRY))
    g = load_params(full).gripper
    assert g.name == "mine" and g.max_opening == 0.1 and g.finger_length == 0.05
    # a preset by name needs none of them
    preset = tmp_path / "franka.toml"
    preset.write_text('[gripper]\nname = "franka"\nmax_opening = 0.07\n')
    assert load_params(preset).gripper.finger_length == PRESETS["franka"]["finger_length"]


@pytest.mark.parametrize("values, words", [
    ([0, 0, 0.2, 0, 0, 90], "radians"), ([0, 0, 150, 0, 0, 0], "in metres"),
    ([1e300, 0, 0, 0, 0, 0], "in metres"), ([float("nan"), 0, 0, 0, 0, 0], "finite")])
def test_a_tcp_offset_in_degrees_or_millimetres_is_refused(tmp_path, values, words):
    with pytest.raises(InvalidParameter, match=words):
        PlanParams().replace(gripper={"tcp_from_flange": tuple(values)})
    assert PlanParams().replace(gripper={"tcp_from_flange": (0, 0, 0.2, 0, 0, 1.57)})


def test_the_gripper_flag_takes_a_label_of_ones_own_with_its_geometry(tmp_path, capsys):
    import numpy as np

    from pairgrasp.app.cli import main
    from pairgrasp.synthetic.shapes import revolving_body_cloud

    cloud = tmp_path / "rb.npy"
    np.save(cloud, revolving_body_cloud(n=4000, seed=1))
    assert main(["plan", str(cloud), "--gripper", "rg2", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing: max_opening" in err and "usage" not in err
    sizes = ["--max-opening", "0.11", "--finger-length", "0.05", "--finger-width", "0.01",
             "--finger-thickness", "0.02", "--tip-depth", "0.02", "--palm-depth", "0.08",
             "--palm-span", "0.15", "--palm-width", "0.07"]
    out = tmp_path / "plan.json"
    assert main(["plan", str(cloud), "--gripper", "rg2", *sizes, "--json", str(out)]) == 0
    assert "hand rg2: opening 0.11 m" in capsys.readouterr().out
    hand = json.loads(out.read_text())["gripper"]
    assert hand["name"] == "rg2" and hand["max_opening"] == 0.11 and hand["palm_width"] == 0.07

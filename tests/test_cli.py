import json

import pytest

from hoijax.cli import main


def test_describe_json(capsys):
    assert main(["describe", "--object", "smallbox", "--json"]) == 0
    facts = json.loads(capsys.readouterr().out)
    assert facts["nu"] == 153 and facts["nv"] == 165 and facts["nbody"] == 54
    assert facts["body_names"][0] == "Pelvis" and len(facts["body_names"]) == 52
    assert facts["object"]["hulls"] >= 1 and max(facts["object"]["vertices_per_hull"]) <= 32
    assert abs(facts["control_dt_s"] - 1 / 30) < 1e-9


def test_describe_rejects_unknown_object(capsys):
    assert main(["describe", "--object", "chair"]) == 2
    assert "unknown object 'chair'" in capsys.readouterr().err


def test_eval_expert_without_a_trained_expert_is_a_one_line_error(capsys, monkeypatch, tmp_path):
    import hoijax.experts.shipped as shipped
    from hoijax.cli import main

    monkeypatch.setattr(shipped, "CHECKPOINTS", tmp_path)  # a clone that ships no expert
    assert main(["eval-expert", "--expert", "full_body", "--clips", "deepmimic_run"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no trained 'full_body' expert is shipped yet" in err


def test_eval_expert_rejects_a_checkpoint_for_pd(capsys):
    from hoijax.cli import main

    assert main(["eval-expert", "--checkpoint", "data/checkpoints/expert_full_body_cpu",
                 "--clips", "deepmimic_run"]) == 2
    assert "needs --expert full_body or hoi" in capsys.readouterr().err


def test_default_checkpoint_finds_the_cpu_variant(tmp_path):
    from hoijax.experts.shipped import default_checkpoint

    (tmp_path / "expert_full_body_cpu").mkdir()
    (tmp_path / "expert_full_body_cpu" / "policy.msgpack").write_bytes(b"")
    assert default_checkpoint("full_body", root=tmp_path) == tmp_path / "expert_full_body_cpu"
    (tmp_path / "expert_full_body").mkdir()
    (tmp_path / "expert_full_body" / "policy.msgpack").write_bytes(b"")
    assert default_checkpoint("full_body", root=tmp_path) == tmp_path / "expert_full_body"
    with pytest.raises(FileNotFoundError, match="'hoi' expert"):
        default_checkpoint("hoi", "smallbox", root=tmp_path)


def _stand_and_fly_pack(tmp_path, T: int):
    """A clip pack of two T-frame references: 'stand' (the rest pose on the floor) and 'fly' (rising 1.5 m)."""
    import numpy as np

    from hoijax.assets.scene import build_model
    from hoijax.data.clip import from_arrays, save_clip_pack
    from hoijax.envs.core import standing_height

    h = standing_height(build_model(None)) + 0.002
    stand = lambda name, z: from_arrays(name, 30.0, np.stack([np.zeros(T), np.zeros(T), z], -1),  # noqa: E731
                                        np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 153)))
    pack = tmp_path / "pack.npz"
    save_clip_pack(pack, [stand("stand", np.full(T, h)), stand("fly", h + np.linspace(0.0, 1.5, T))])
    return pack


def test_eval_expert_takes_clips_from_a_pack(tmp_path, capsys):
    pack = _stand_and_fly_pack(tmp_path, 45)
    assert main(["eval-expert", "--pack", str(pack), "--clips", "stand", "walk"]) == 2
    assert "['walk'] are not in" in capsys.readouterr().err
    assert main(["eval-expert", "--pack", str(pack), "--clips", "stand", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["clip"] for r in out["per_clip"]] == ["stand"] and out["per_clip"][0]["success"]
    # from two starts, 1 s (30 frames) before the end at the latest: frames 0 and 14
    assert main(["eval-expert", "--pack", str(pack), "--clips", "stand", "--starts", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [(r["clip"], r["frames"]) for r in out["per_clip"]] == [("stand@0", 45), ("stand@14", 31)]
    assert out["starts"] == 2 and out["success_rate"] == 1.0
    # the same clip 0.3 m up (start state included): the body drops more than PHC's 0.25 m below it
    assert main(["eval-expert", "--pack", str(pack), "--clips", "stand", "--reference-lift", "0.3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reference_lift"] == 0.3 and not out["per_clip"][0]["success"]
    assert out["per_clip"][0]["duration_s"] < 0.5
    # judged by UHC's rule instead (mean body error over 0.5 m), the same 0.3 m drop is no failure
    assert main(["eval-expert", "--pack", str(pack), "--clips", "stand", "--reference-lift", "0.3",
                 "--rule", "uhc", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rule"] == "uhc" and out["per_clip"][0]["success"] and out["mpjpe_mm"] > 250.0



def test_eval_expert_repeats_lift_each_repeat_and_report_the_spread(tmp_path, capsys):
    pack = _stand_and_fly_pack(tmp_path, 45)
    base = ["eval-expert", "--pack", str(pack), "--clips", "stand", "--starts", "2", "--json"]
    assert main(base) == 0
    plain = json.loads(capsys.readouterr().out)
    # repeat 0 as given, repeat 1 with 0.3 m more: standing, then the drop of the --reference-lift 0.3 case
    assert main([*base, "--repeats", "2", "--repeat-lift", "0.3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["reference_lift"] for r in out["repeats"]] == [0.0, 0.3]
    assert [r["success_rate"] for r in out["repeats"]] == [1.0, 0.0]
    assert out["success_rate_range"] == [0.0, 1.0] and out["success_rate_mean"] == 0.5
    assert [r["success_fraction"] for r in out["per_clip"]] == [0.5, 0.5]
    assert out["success_rate"] == plain["success_rate"]  # the headline is the first repeat's
    assert [r["mpjpe_mm"] for r in out["per_clip"]] == [r["mpjpe_mm"] for r in plain["per_clip"]]
    assert main([*base, "--repeats", "0"]) == 2
    assert "--repeats 0" in capsys.readouterr().err
    assert main([*base, "--repeats", "2", "--repeat-lift", "0"]) == 2
    assert "--repeat-lift 0.0" in capsys.readouterr().err


def test_eval_expert_selects_clips_by_name_part_and_by_what_the_checkpoint_trained_on(tmp_path, capsys):
    import shutil

    pack = _stand_and_fly_pack(tmp_path, 20)
    assert main(["eval-expert", "--pack", str(pack), "--include", "ly,nothing", "--json"]) == 0
    assert [r["clip"] for r in json.loads(capsys.readouterr().out)["per_clip"]] == ["fly"]
    assert main(["eval-expert", "--pack", str(pack), "--include", "walk"]) == 2
    assert "no clip of" in capsys.readouterr().err
    assert main(["eval-expert", "--clips", "deepmimic_run", "--include", "run"]) == 2
    assert "select from --pack or --corpus" in capsys.readouterr().err
    assert main(["eval-expert", "--pack", str(pack), "--trained-clips"]) == 2
    assert "needs --expert full_body or hoi" in capsys.readouterr().err
    # a shipped expert whose manifest says it trained on 'stand' alone: only 'stand' plays
    ckpt = tmp_path / "expert"
    shutil.copytree("data/checkpoints/expert_full_body_cpu", ckpt)
    manifest = json.loads((ckpt / "manifest.json").read_text())
    (ckpt / "manifest.json").write_text(json.dumps({**manifest, "clips": ["stand", "walk"]}))
    args = ["eval-expert", "--expert", "full_body", "--hands", "rigid", "--checkpoint", str(ckpt),
            "--pack", str(pack)]
    assert main([*args, "--trained-clips", "--json"]) == 0
    assert [r["clip"] for r in json.loads(capsys.readouterr().out)["per_clip"]] == ["stand"]
    assert main([*args, "--include", "fly", "--trained-clips"]) == 2
    assert "none of the selected clips is among the 2" in capsys.readouterr().err


def test_eval_expert_traces_every_step_of_every_clip(tmp_path, capsys):
    pack = _stand_and_fly_pack(tmp_path, 45)
    trace = tmp_path / "out" / "trace.jsonl"
    assert main(["eval-expert", "--pack", str(pack), "--trace", str(trace), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = [json.loads(line) for line in trace.read_text().splitlines()]
    for r in out["per_clip"]:  # the standing clip's 44 steps; the flying clip's until it failed, that step too
        mine = [row for row in rows if row["clip"] == r["clip"]]
        assert len(mine) == round(r["duration_s"] * 30) + (0 if r["success"] else 1)
        assert [row["frame"] for row in mine] == list(range(1, len(mine) + 1))
    fly = [row for row in rows if row["clip"] == "fly"]
    assert fly[-1]["body_err_mean_m"] > 0.25 > fly[-2]["body_err_mean_m"]
    assert main(["eval-expert", "--pack", str(pack), "--backend", "mjx", "--trace", str(trace)]) == 2
    err = capsys.readouterr().err
    assert "--trace" in err and "needs --backend c" in err


def test_eval_expert_pd_on_object_clips_plays_the_object_and_judges_it(tmp_path, capsys):
    """PD on HOI clips runs in the object's scene under the HOI rule: a box whose reference flies up
    fails on the object alone, though the body tracks the same standing pose in both clips."""
    import numpy as np

    from hoijax.assets.objects import load_object
    from hoijax.assets.scene import build_model
    from hoijax.data.clip import from_arrays, save_clip_pack
    from hoijax.envs.core import standing_height

    h = standing_height(build_model(None)) + 0.002
    rest = -float(load_object("smallbox").surface_points[:, 2].min())  # the box's origin height on the floor
    T = 45
    quat = np.tile([1.0, 0, 0, 0], (T, 1))

    def clip(name, object_z):
        return from_arrays(name, 30.0, np.stack([np.zeros(T), np.zeros(T), np.full(T, h)], -1), quat,
                           np.zeros((T, 153)), object_name="smallbox",
                           object_pos=np.stack([np.ones(T), np.zeros(T), object_z], -1), object_quat=quat)

    pack = tmp_path / "pack.npz"
    save_clip_pack(pack, [clip("box_rests", np.full(T, rest)), clip("box_flies", rest + np.linspace(0, 1.5, T))])
    assert main(["eval-expert", "--pack", str(pack), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rule"] == "intermimic+object"
    rests, flies = out["per_clip"]
    assert rests["success"] and rests["duration_s"] > 1.4
    # the reference rises 1.5 m in 1.5 s while the box stays on the floor: 0.3 m apart after ~0.3 s
    assert not flies["success"] and 0.2 < flies["duration_s"] < 0.5


def test_eval_expert_in_warp_prints_only_its_json(tmp_path, capsys):
    """--backend warp (MJX's MuJoCo Warp physics, on the CPU here): standing is held, a reference that flies off
    is not, and Warp's own banner and kernel-load lines stay off stdout (it must parse as one JSON document)."""
    pack = _stand_and_fly_pack(tmp_path, 20)
    assert main(["eval-expert", "--pack", str(pack), "--backend", "warp", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["backend"] == "warp"
    assert {r["clip"]: r["success"] for r in out["per_clip"]} == {"stand": True, "fly": False}

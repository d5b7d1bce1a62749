"""The report's rendered trials (harness.report.rendered / rendering) on a tiny real sweep:
real MuJoCo, real rendering. The scenes and films chosen are the ones the module says,
re-simulating them gives the outcomes the sweep recorded, every PNG is in report.md with
its caption and shows the object, a re-run keeps them, and where nothing can be rendered
the section says so in one line and the report goes on."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from harness.experiment.config import load_config
from harness.experiment.sweep import run_sweep
from harness.report import rendered as R
from harness.report import rendering, write_report
from harness.report.tables import prepare_grasps

# One object, the uniform planner and the unfiltered random control (its grasps fail to
# settle), a magnitude at which some grasps hold in every direction and some do not: all
# three films have a subject (checked below).
TINY = """
[sweep]
name = "pics"
seed = 3
output = "{out}"
repetitions = 1
[objects]
names = ["box"]
[planner]
strategies = ["uniform", "random"]
samples = 200
max_iterations = 3
iterations = {{random = 60}}
max_grasps = 40
keep_grasps = 6
time_limit_s = 60.0
[friction]
mu = [0.5]
[simulation]
window_s = 0.1
[disturbances]
magnitudes = [0.15]
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("rendered")
    (tmp / "tiny.toml").write_text(TINY.format(out=tmp / "results"))
    out = tmp / "results" / "pics"
    run_sweep(load_config(tmp / "tiny.toml"), out_dir=out, workers=1, progress=False)
    write_report(out)
    return out


def _copy(folder: Path, dst: Path) -> Path:
    shutil.copytree(folder, dst)
    return dst


def _report(folder: Path) -> tuple[dict, str]:
    return (json.loads((folder / "report.json").read_text()),
            (folder / "report.md").read_text())


def _section(md: str) -> str:
    start = md.index("## Rendered trials")
    return md[start:md.index("\n## ", start + 1)]


def _warm_share(img: np.ndarray) -> float:
    """Share of the pixels in the object's colour (a warm tan: red well above blue)."""
    px = img.astype(int)
    return float(((px[..., 0] - px[..., 2] > 40) & (px[..., 0] > 90)).mean())


def test_the_picks_are_the_ones_the_module_describes(folder):
    rep, _ = _report(folder)
    picks = rep["rendered_picks"]
    g = prepare_grasps(pd.read_csv(folder / "grasps.csv"))
    metric = picks["metric"]
    shaken = g[g["trials"] > 0]
    eps = shaken[metric].astype(float)
    # the scenes: best and worst shaken grasp per strategy
    panels = {(p["strategy"], p["which"]): p for p in picks["scenes"]["box"]}
    for s, d in shaken.groupby("strategy"):
        e = d[metric].astype(float)
        assert panels[(s, "best")]["eps"] == pytest.approx(e.max())
        assert panels[(s, "worst")]["eps"] == pytest.approx(e.min())
        assert panels[(s, "best")]["of"] == len(d)
    # the films: each kind has a subject in this sweep, the extreme of its kind
    f = picks["films"]
    assert all(f[k] is not None for k in R.FILM_KINDS), f
    failed = shaken[shaken["settled"] & ~shaken["held_all"]]
    assert f["dropped"]["eps"] == pytest.approx(eps[failed.index].max())
    held = shaken[shaken["held_all"]]
    assert f["held"]["eps"] == pytest.approx(eps[held.index].min())
    assert f["unsettled"]["eps"] == pytest.approx(eps[shaken[~shaken["settled"]].index].max())
    # the dropped film's trial: a failed one, in the direction that failed at the lowest
    # magnitude (one magnitude here: the direction with the most failed trials, then the
    # first)
    tr = pd.read_csv(folder / "trials.csv")
    mine = tr[(tr["task_id"] == f["dropped"]["task_id"]) & (tr["grasp_id"] == f["dropped"]
                                                           ["grasp_id"]) & ~tr["control"]]
    bad = mine[~mine["held"]]
    assert f["dropped"]["direction"] in set(bad["direction"])
    assert f["dropped"]["trial_status"] == bad[bad["direction"] == f["dropped"]["direction"]
                                               ]["status"].iloc[0]
    # the held film's trial: one of its largest-magnitude trials, the one that moved most
    mine = tr[(tr["task_id"] == f["held"]["task_id"]) & (tr["grasp_id"] == f["held"]
                                                        ["grasp_id"]) & ~tr["control"]]
    top = mine[mine["magnitude"] == mine["magnitude"].max()]
    assert f["held"]["direction"] == top.loc[top["translation_m"].idxmax(), "direction"]


def test_the_section_shows_every_picture_it_renders_with_its_caption(folder):
    rep, md = _report(folder)
    done = rep["rendered"]
    assert done["note"] is None and not done["why_not"]
    files = R.rendered_files(rep)
    assert sorted(files) == sorted(["rendered_box.png"] + [R.film_file_name(k)
                                                           for k in R.FILM_KINDS])
    on_disk = sorted(p.name for p in folder.glob("rendered_*.png"))
    assert on_disk == sorted(files) and set(files) <= set(rep["plots"])
    sec = _section(md)
    shown = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", sec)
    assert sorted(shown) == sorted(files)
    # its place: right after the strategy table
    assert md.index("## Strategies compared") < md.index("## Rendered trials") < \
        md.index("## Plots")
    lines = sec.splitlines()
    for name in files:
        i = next(k for k, ln in enumerate(lines) if f"]({name})" in ln)
        caption = lines[i + 2]   # the one line under the picture
        assert caption and not caption.startswith(("!", "#", "("))
        assert "box" in caption and "grasp " in caption and "ε_L1" in caption
    film = {k: done["films"][k] for k in R.FILM_KINDS}
    for k in ("dropped", "held"):
        cap = R.film_caption(k, film[k], "ε_L1")
        assert cap in sec
        assert f"direction {film[k]['direction']} at {film[k]['magnitude']:.3g} × grip" in cap
        assert str(film[k]["grasp_id"]) in cap and film[k]["strategy"] in cap
    assert "settle phase" in R.film_caption("unsettled", film["unsettled"], "ε_L1")


def test_re_simulating_gives_the_outcomes_the_sweep_recorded(folder):
    """The scene and protocol rebuilt from config.toml as TOML, each grasp's mu_sim and
    shake seed: the same settle and trial outcomes as the sweep's (deterministic)."""
    rep, sec = _report(folder)
    done = rep["rendered"]
    for p in done["scenes"]["box"]["panels"]:
        assert p["resim_settle"] == (p["status"] or "settled"), p
    for k in ("dropped", "held"):
        f = done["films"][k]
        assert f["resim_status"] == f["trial_status"], f
    assert done["films"]["unsettled"]["resim_status"] == done["films"]["unsettled"]["status"]
    assert "re-simulated: the same" in _section(sec)
    # the rebuilt configs are the experiment's own (config.py is not imported by the
    # report: the same values reached through plain TOML)
    import tomllib

    from harness.core.seeds import seed_streams, stream_seed
    cfg = load_config(folder / "config.toml")
    keys = rendering.sim_setup(tomllib.loads((folder / "config.toml").read_text()))
    assert rendering._scene(keys, 0.5, cfg.objects.density) == cfg.scene_config(0.5)
    g = pd.read_csv(folder / "grasps.csv")
    seed = stream_seed(seed_streams(int(g["seed"][0]), g["seed_key"][0])["shake"])
    from harness.sim.protocol import ShakeConfig
    assert ShakeConfig.of(**keys[2], seed=seed) == cfg.shake_config(seed)
    assert keys[3] == cfg.coacd


def test_the_pictures_show_the_object(folder):
    with Image.open(folder / "rendered_box.png") as im:
        scene = np.asarray(im.convert("RGB"))
    w, h = rendering.SCENE_SIZE
    assert scene.shape[0] > 2 * h and scene.shape[1] >= 2 * w   # 2 strategies x 2 rows
    assert 0.04 < _warm_share(scene) < 0.6
    fw, fh = rendering.FILM_SIZE
    for k in R.FILM_KINDS:
        with Image.open(folder / R.film_file_name(k)) as im:
            strip = np.asarray(im.convert("RGB"))
        band = strip.shape[0] - fh
        frames = [strip[band:, i * (fw + 4):i * (fw + 4) + fw]
                  for i in range((strip.shape[1] + 4) // (fw + 4))]
        assert len(frames) >= 2
        assert all(0.03 < _warm_share(f) < 0.8 for f in frames), k
    # the settle film moves: the tips approach and the object falls out of the grasp
    with Image.open(folder / R.film_file_name("unsettled")) as im:
        strip = np.asarray(im.convert("RGB"))
    band = strip.shape[0] - fh
    assert np.any(strip[band:, :fw] != strip[band:, -fw:])


def test_an_unchanged_folder_is_not_rendered_again(folder, tmp_path):
    d = _copy(folder, tmp_path / "again")
    before = {p.name: p.read_bytes() for p in d.glob("rendered_*.png")}
    stages: list[str] = []
    rep0, md0 = _report(d)
    write_report(d, progress=stages.append)
    rep, md = _report(d)
    assert any("rendered trials" in s and "4 unchanged" in s and "kept" in s
               and "to render" not in s for s in stages), stages
    assert {p.name: p.read_bytes() for p in d.glob("rendered_*.png")} == before
    assert _section(md) == _section(md0) and rep["rendered"] == rep0["rendered"]
    # a picture removed since is rendered again, the others are kept
    (d / "rendered_film_held.png").unlink()
    stages.clear()
    write_report(d, progress=stages.append)
    assert any("3 unchanged" in s and "1 to render" in s for s in stages), stages
    assert (d / "rendered_film_held.png").read_bytes() == before["rendered_film_held.png"]


def test_no_gl_context_one_line_and_the_report_goes_on(folder, tmp_path, monkeypatch):
    from harness.sim import render

    class NoContext:
        def __init__(self, *a, **k):
            raise render.RenderUnavailable("no offscreen GL context (test); on a headless "
                                           "machine set MUJOCO_GL=egl")
    d = _copy(folder, tmp_path / "nogl")
    for p in [*d.glob("rendered_*.png"), d / "report.json"]:
        p.unlink()
    monkeypatch.setattr(render, "Painter", NoContext)
    write_report(d)
    rep, md = _report(d)
    sec = _section(md)
    notes = [ln for ln in sec.splitlines() if ln.startswith("(")]
    assert notes == ["(No rendered trials here: no offscreen GL context (test); on a "
                     "headless machine set MUJOCO_GL=egl)"]
    assert "![" not in sec and not list(d.glob("rendered_*.png"))
    # the drawings and the rest of the report are there
    assert (d / "grasps_box.png").is_file() and "## Plots" in md and "grasps_box.png" in md


@pytest.mark.parametrize("edit, says", [
    (lambda t: t.replace("[simulation]\n", "[simulation]\nfinger_colour = 1\n"),
     "config.toml has keys this version does not know (finger_colour)"),
    (lambda t: t.replace("timestep_s = 0.002", "timestep_s = -1.0"),
     "config.toml's simulation cannot be built by this version: timestep_s"),
    (lambda t: t.replace("[simulation]\n", "[simulation_old]\n"),
     "config.toml has no [simulation] section"),
])
def test_a_config_this_version_cannot_build_is_one_line(folder, tmp_path, edit, says):
    d = _copy(folder, tmp_path / "cfg")
    for p in [*d.glob("rendered_*.png"), d / "report.json"]:
        p.unlink()
    cfg = d / "config.toml"
    cfg.write_text(edit(cfg.read_text()))
    write_report(d)
    _, md = _report(d)
    sec = _section(md)
    notes = [ln for ln in sec.splitlines() if ln.startswith("(")]
    assert len(notes) == 1 and notes[0].startswith(f"(No rendered trials: {says}"), notes
    assert not list(d.glob("rendered_*.png")) and "## Plots" in md


def test_an_unexpected_error_is_one_line_too(folder, tmp_path, monkeypatch):
    """The pictures are an extra: even an error nobody planned for (here: the captions
    break) leaves the report whole, with the error named in one line."""
    def broken(*a, **k):
        raise RuntimeError("caption font exploded")
    d = _copy(folder, tmp_path / "bug")
    (d / "report.json").unlink()
    monkeypatch.setattr(rendering, "captioned", broken)
    write_report(d)
    _, md = _report(d)
    notes = [ln for ln in _section(md).splitlines() if ln.startswith("(")]
    assert notes == ["(No rendered trials: RuntimeError: caption font exploded (a bug: "
                     "please report it))"]
    assert "## Plots" in md and "grasps_box.png" in md

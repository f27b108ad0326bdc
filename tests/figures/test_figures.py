"""Figures and their commands write valid, non-empty images; curve statistics vs scipy."""

import json

import numpy as np
import pyarrow as pa
import pytest
from PIL import Image
from scipy import stats
from typer.testing import CliRunner

from hebbx import figures
from hebbx.cli import app
from hebbx.control import make_controller
from hebbx.figures.curves import generation_curves, mean_ci, step_curves
from hebbx.sim import preset
from hebbx.tasks.swarm import record_trial

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MIN_BYTES = 5_000
runner = CliRunner()


def assert_valid_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert len(data) > MIN_BYTES, f"{path} is suspiciously small ({len(data)} bytes)"
    with Image.open(path) as im:
        im.verify()


def assert_written(paths, stem):
    by_suffix = {p.suffix: p for p in paths}
    assert set(by_suffix) == {".png", ".pdf"}
    assert all(p.stem == stem for p in paths)
    assert_valid_png(by_suffix[".png"])
    assert by_suffix[".pdf"].read_bytes()[:5] == b"%PDF-"


# --- curve statistics -------------------------------------------------------------------


def test_mean_ci_matches_scipy_t_interval_per_column():
    rng = np.random.default_rng(0)
    values = rng.normal(size=(6, 4))
    values[0, 1] = values[1, 1] = np.nan  # column 1: only 4 runs
    values[:-1, 3] = np.nan  # column 3: one run, no band
    mean, lo, hi, n = mean_ci(values)
    for j in range(3):
        col = values[:, j][~np.isnan(values[:, j])]
        a, b = stats.t.interval(0.95, col.size - 1, loc=col.mean(), scale=stats.sem(col))
        assert n[j] == col.size
        assert mean[j] == pytest.approx(col.mean())
        assert (lo[j], hi[j]) == pytest.approx((a, b))
    assert n[3] == 1 and mean[3] == values[-1, 3] and np.isnan(lo[3]) and np.isnan(hi[3])


def _generation_table(methods=("hebbian", "baseline"), runs=3, gens=5, seed=0):
    rng = np.random.default_rng(seed)
    rows = {"method": [], "run": [], "generation": [], "best": []}
    for m in methods:
        for r in range(runs):
            for g in range(gens):
                rows["method"].append(m)
                rows["run"].append(r)
                rows["generation"].append(g)
                rows["best"].append(0.2 + 0.05 * g + rng.normal(0, 0.02))
    return pa.table(rows)


def test_generation_curves_are_mean_and_max_over_runs_per_generation():
    table = _generation_table(gens=4).slice(0, 11)  # hebbian run 2 stops after generation 2
    c = generation_curves(table)["hebbian"]
    best = np.asarray(table["best"].to_pylist())
    runs = [best[0:4], best[4:8], best[8:11]]
    for g in range(4):
        present = [r[g] for r in runs if g < len(r)]
        assert c.n[g] == len(present)
        assert c.mean[g] == pytest.approx(np.mean(present))
        assert c.best[g] == max(present)


def test_generation_curves_reject_duplicate_rows():
    table = pa.table(
        {"method": ["a", "a"], "run": [0, 0], "generation": [1, 1], "best": [0.1, 0.2]}
    )
    with pytest.raises(ValueError, match="two rows"):
        generation_curves(table)


def test_step_curves_interpolate_each_run_and_pick_the_best_final_run():
    table = {
        "run": [0, 0, 0, 1, 1, 1],
        "step": [0, 50, 100, 0, 40, 80],
        "episode_return": [-10.0, -5.0, -1.0, -8.0, 0.0, 2.0],
    }
    c = step_curves(table, points=11)
    assert np.allclose(c.x, np.linspace(0, 100, 11))
    run0 = np.interp(c.x, [0, 50, 100], [-10, -5, -1])
    run1 = np.where(c.x <= 80, np.interp(c.x, [0, 40, 80], [-8, 0, 2]), np.nan)
    np.testing.assert_allclose(c.best, run1)  # final 2.0 beats -1.0
    both = c.x <= 80
    np.testing.assert_allclose(c.mean[both], (run0[both] + run1[both]) / 2)
    np.testing.assert_allclose(c.mean[~both], run0[~both])
    assert c.n.tolist() == [2] * 9 + [1] * 2


# --- figure functions -------------------------------------------------------------------


def test_learning_curves_png(tmp_path):
    assert_written(figures.plot_learning_curves(_generation_table(), tmp_path), "learning_curves")


def test_learning_curves_unknown_method_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="not in the table"):
        figures.plot_learning_curves(_generation_table(), tmp_path, methods=["nope"])


def test_architecture_grid_png(tmp_path):
    parts = []
    for depth, width in [(1, 3), (1, 9), (2, 9), (3, 3)]:
        t = _generation_table(methods=("mlp",), runs=2, gens=4, seed=depth * 10 + width)
        parts.append(
            t.append_column("depth", pa.array([depth] * t.num_rows)).append_column(
                "width", pa.array([width] * t.num_rows)
            )
        )
    paths = figures.plot_architecture_grid(pa.concat_tables(parts), tmp_path)
    assert_written(paths, "architecture_grid")


def test_marl_curves_png(tmp_path):
    rng = np.random.default_rng(1)
    rows = {"method": [], "env": [], "run": [], "step": [], "episode_return": []}
    for env in ("multiwalker_v9", "waterworld_v4"):
        for m in ("hebbian", "maddpg", "matd3", "baseline"):
            for r in range(3):
                steps = np.sort(rng.uniform(0, 1e5, 12))
                rows["method"] += [m] * 12
                rows["env"] += [env] * 12
                rows["run"] += [r] * 12
                rows["step"] += steps.tolist()
                rows["episode_return"] += (-100 + steps / 1e3 + rng.normal(0, 5, 12)).tolist()
    assert_written(figures.plot_marl_curves(pa.table(rows), tmp_path, smooth=3), "marl_curves")


def test_reality_gap_png(tmp_path):
    table = {
        "method": ["baseline"] * 5 + ["baseline_a"] * 5 + ["hebbian"] * 5,
        "fitness": np.random.default_rng(2).uniform(0.4, 0.8, 15),
    }
    assert_written(figures.plot_reality_gap(table, tmp_path), "reality_gap")
    paths = figures.plot_reality_gap(
        table, tmp_path, name="gap_real", real={"hebbian": [0.7, 0.72, 0.69]}
    )
    assert_written(paths, "gap_real")


def test_light_maps_png(tmp_path):
    assert_written(figures.plot_light_maps(tmp_path), "light_maps")


@pytest.fixture(scope="module")
def hebbian_trials():
    """Static and dynamic 20 s trials of a random Hebbian genome, weights every 10 steps."""
    ctrl = make_controller("hebbian")
    genome = np.random.default_rng(3).uniform(-1, 1, ctrl.genome_size)
    out = {}
    for name, cfg in (
        ("static", preset("circular", trial_s=20.0)),
        ("dynamic", preset("dynamic", trial_s=20.0, switch_time_s=10.0)),
    ):
        state, rec = record_trial(ctrl, genome, cfg, 5, swarm_size=6, every=10, weights=True)
        out[name] = (cfg, state, rec)
    return out


def test_trajectories_png_with_a_dynamic_switch(tmp_path, hebbian_trials):
    row = [
        figures.Trajectory(name, rec["pos"][0], rec["step"] * cfg.dt, cfg)
        for name, (cfg, _, rec) in hebbian_trials.items()
    ]
    assert_written(figures.plot_trajectories([row, row[:1]], tmp_path), "trajectories")


def test_trial_from_records_appends_the_final_weights(hebbian_trials):
    cfg, state, rec = hebbian_trials["static"]
    trial = figures.trial_from_records(rec, cfg.dt, state.weights[0].T, state.t)
    assert trial.weights.shape == (rec["weights"].shape[1] + 1, 6, 180)
    assert trial.weight_times_s[-1] == pytest.approx(20.0)
    np.testing.assert_array_equal(trial.weights[-1], state.weights[0].T)
    np.testing.assert_array_equal(trial.weights[:-1], rec["weights"][0])


def test_weight_dynamics_png(tmp_path, hebbian_trials):
    trials = [
        figures.trial_from_records(rec, cfg.dt, state.weights[0].T, state.t)
        for cfg, state, rec in hebbian_trials.values()
    ]
    assert_written(figures.plot_weight_dynamics(*trials, 10.0, tmp_path), "weight_dynamics")


def test_replay_gif(tmp_path, hebbian_trials):
    cfg, _, rec = hebbian_trials["dynamic"]
    path = figures.animate_trial(rec, cfg, tmp_path / "trial.gif", fps=5, frame_stride=2)
    data = path.read_bytes()
    assert data[:6] == b"GIF89a"
    with Image.open(path) as im:
        assert im.n_frames == len(rec["step"][::2])


# --- commands, from a small stored run --------------------------------------------------


@pytest.fixture(scope="module")
def stored_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    runs = {}
    for controller, seed in (("hebbian", 0), ("hebbian", 1), ("baseline", 0)):
        result = runner.invoke(
            app,
            [
                "evolve",
                "--controller",
                controller,
                "--generations",
                "2",
                "--population",
                "4",
                "--repeats",
                "1",
                "--swarm-size",
                "4",
                "--trial-s",
                "5",
                "--seed",
                str(seed),
                "--out",
                str(root),
            ],
        )
        assert result.exit_code == 0, result.output
        runs[(controller, seed)] = (
            root / "adhoc" / "evolve" / f"{controller}-circular-s{seed}-g2-p4-n4-r1-t5"
        )
    return runs


def _invoke(args):
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return result


def test_figures_maps_command(tmp_path):
    _invoke(["figures", "maps", "--out", str(tmp_path)])
    assert_valid_png(tmp_path / "light_maps.png")


def test_figures_trajectories_command(tmp_path, stored_runs):
    _invoke(
        [
            "figures",
            "trajectories",
            str(stored_runs[("hebbian", 0)]),
            str(stored_runs[("baseline", 0)]),
            "--arena",
            "linear",
            "--arena",
            "dynamic",
            "--switch-s",
            "10",
            "--trial-s",
            "20",
            "--swarm-size",
            "5",
            "--out",
            str(tmp_path),
        ]
    )
    assert_valid_png(tmp_path / "trajectories.png")


def test_figures_dynamics_command(tmp_path, stored_runs):
    _invoke(
        [
            "figures",
            "dynamics",
            str(stored_runs[("hebbian", 0)]),
            "--trial-s",
            "20",
            "--switch-s",
            "10",
            "--swarm-size",
            "5",
            "--out",
            str(tmp_path),
        ]
    )
    assert_valid_png(tmp_path / "weight_dynamics.png")


def test_figures_dynamics_refuses_a_fixed_weight_controller(tmp_path, stored_runs):
    result = runner.invoke(
        app,
        [
            "figures",
            "dynamics",
            str(stored_runs[("baseline", 0)]),
            "--trial-s",
            "20",
            "--switch-s",
            "10",
            "--out",
            str(tmp_path),
        ],
    )
    assert result.exit_code == 2
    assert "plastic" in result.output


def test_figures_curves_command_pools_runs_per_controller(tmp_path, stored_runs, monkeypatch):
    """Two Hebbian runs and one Baseline run: two curves, each the mean (line), 95% t band
    and max (dots) over its controller's runs per generation of the stored tables, in
    whichever order the runs are named."""
    import pyarrow.parquet as pq

    import hebbx.figures.curves as curves_module

    best = {}  # legend label -> [run][generation] of the stored "best"
    for (controller, _seed), run in stored_runs.items():
        table = pq.read_table(run / "generations.parquet")
        assert table.column("generation").to_pylist() == [0, 1]
        best.setdefault(controller.capitalize(), []).append(table.column("best").to_pylist())
    drawn = []  # the figures the command saves, to read their curves back
    save = curves_module.save

    def keep(fig, *args, **kwargs):
        drawn.append(fig)
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(curves_module, "save", keep)
    for runs in (list(stored_runs.values()), list(stored_runs.values())[::-1]):
        _invoke(["figures", "curves", *map(str, runs), "--out", str(tmp_path)])
        assert_valid_png(tmp_path / "learning_curves.png")
        (ax,) = drawn.pop().axes
        means = [line for line in ax.lines if not line.get_label().startswith("_")]
        assert sorted(line.get_label() for line in means) == sorted(best)  # one per controller
        assert len(ax.lines) == 2 * len(best)  # each mean line followed by its dots
        for k, mean in enumerate(means):
            values = np.array(best[mean.get_label()])
            dots = ax.lines[ax.lines.index(mean) + 1]
            np.testing.assert_allclose(mean.get_xdata(), [0, 1])
            np.testing.assert_allclose(mean.get_ydata(), values.mean(axis=0), rtol=1e-12)
            np.testing.assert_allclose(dots.get_ydata(), values.max(axis=0), rtol=1e-12)
            if len(values) > 1:  # the band: Student t interval of the runs' mean
                band = ax.collections[k].get_paths()[0].vertices
                for g in (0, 1):
                    lo, hi = stats.t.interval(
                        0.95,
                        len(values) - 1,
                        loc=values[:, g].mean(),
                        scale=stats.sem(values[:, g]),
                    )
                    ys = band[band[:, 0] == g, 1]
                    assert (ys.min(), ys.max()) == pytest.approx((lo, hi))


def test_replay_command_writes_a_gif(tmp_path, stored_runs):
    out = tmp_path / "trial.gif"
    _invoke(
        [
            "replay",
            str(stored_runs[("hebbian", 1)]),
            "--arena",
            "bimodal",
            "--trial-s",
            "20",
            "--swarm-size",
            "5",
            "--every",
            "10",
            "--out",
            str(out),
        ]
    )
    assert out.read_bytes()[:6] == b"GIF89a"


def test_replay_of_a_genome_file_needs_a_controller(tmp_path):
    genome = tmp_path / "g.json"
    genome.write_text(json.dumps([0.0] * 10))
    result = runner.invoke(app, ["replay", str(genome), "--out", str(tmp_path / "x.gif")])
    assert result.exit_code == 2
    assert "--controller" in result.output

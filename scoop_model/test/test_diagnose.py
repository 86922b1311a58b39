"""scoop_diagnose: optional per-scoop columns, the reference GPs and the report on a synthetic database."""

from __future__ import annotations

import dataclasses
import json
import types

import numpy as np
import pytest

from scoop_model import diagnose, evaluate, synthetic, train
from scoop_model.config import TrainConfig
from scoop_model.dataset import file_metadata, load_tasks, spec_to_json, write_table
from scoop_model.errors import ModelError
from scoop_model.features import InputScaling
from scoop_model.model_io import load_model, save_model
from scoop_model.terrain_plans import TerrainPlan
from scoop_perception.patches import PatchSpec

# Traps for a mean trained on the training materials (synthetic.py): Cardboard Sheet looks like
# Shredded Cardboard but gives nothing, Rock looks like Gravel but jams; both look better than
# the Slate beside them, which holds every large scoop.
TEST_PLANS = [
    TerrainPlan(1000, "Partition", ("Cardboard Sheet", "Slate")),
    TerrainPlan(1001, "Partition", ("Slate", "Cardboard Sheet")),
    TerrainPlan(1002, "Partition", ("Rock", "Slate")),
    TerrainPlan(1003, "Partition", ("Slate", "Rock")),
    TerrainPlan(1004, "Single", ("Rock",)),
    TerrainPlan(1005, "Mixture", ("Rock", "Packing Peanuts")),
]


@pytest.fixture(scope="module")
def database(tmp_path_factory):
    root = tmp_path_factory.mktemp("diag")
    meta = file_metadata(None, None, yaw_frame="image")
    write_table(synthetic.synth_rows(TEST_PLANS, n=40, seed=3), root / "test.parquet", meta)
    bare = [
        {k: v for k, v in r.items() if k not in ("tray_x", "tray_y", "scoop_material")}
        for r in synthetic.synth_rows(TEST_PLANS[:2], n=40, seed=3)
    ]
    write_table(bare, root / "published.parquet", meta)
    return root


@pytest.fixture(scope="module")
def model_path(tmp_path_factory, train_tasks):
    cfg = TrainConfig(seed=0, progress=False, max_epochs_mean=8, max_epochs_kernel=3, folds=2)
    module, report = train.train("codega", train_tasks, cfg)
    patch = {"spec": spec_to_json(synthetic.SPEC)}
    return save_model(module, "codega", tmp_path_factory.mktemp("model") / "codega", patch, report)


def test_optional_columns_round_trip_and_are_absent_from_the_published_schema(database):
    tasks = load_tasks(database / "test.parquet", synthetic.SPEC)
    direct = synthetic.synth_tasks(TEST_PLANS, n=40, seed=3)
    for t, d in zip(tasks, direct, strict=True):
        np.testing.assert_allclose(t.tray_xy, d.tray_xy, rtol=1e-6)
        assert t.scoop_material == d.scoop_material
        assert set(t.scoop_material) <= set(t.materials)
        sub = t.subset(np.array([3, 1]))
        assert sub.scoop_material == (t.scoop_material[3], t.scoop_material[1])
        np.testing.assert_array_equal(sub.tray_xy, t.tray_xy[[3, 1]])
    bare = load_tasks(database / "published.parquet", synthetic.SPEC)
    assert all(t.tray_xy is None and t.scoop_material is None for t in bare)
    assert diagnose.oracle_facts_missing(bare) == ["scoop_material", "tray_x/tray_y"]
    assert diagnose.oracle_facts_missing(tasks) == []


def test_the_spatial_oracle_places_a_scoop_at_its_patch_centre_when_the_yaw_is_known():
    t = synthetic.synth_tasks(TEST_PLANS[:1], n=6, seed=3)[0]
    yaw = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2, 0.25, 3.0])
    with_yaw = dataclasses.replace(t, tray_yaw=yaw)
    ahead = PatchSpec().centre_ahead_m
    assert ahead == pytest.approx(24 * 0.9 / 460.0)  # 32 - 8 px of the reference camera, 0.047 m
    got = diagnose.spatial_location(with_yaw, ahead)
    np.testing.assert_allclose(
        got - t.tray_xy, ahead * np.column_stack([np.cos(yaw), np.sin(yaw)]), atol=1e-12
    )
    np.testing.assert_array_equal(diagnose.spatial_location(t, ahead), t.tray_xy)  # no yaw: the start
    np.testing.assert_array_equal(with_yaw.subset(np.array([4, 0])).tray_yaw, yaw[[4, 0]])
    with pytest.raises(ModelError, match="tray_yaw"):
        dataclasses.replace(t, tray_yaw=yaw[:3])


def test_reference_gp_matches_the_closed_form_posterior():
    task = synthetic.synth_tasks(TEST_PLANS[:1], n=12, seed=0)[0]
    prior = np.full(len(task), 2e-5)
    k = diagnose.same_material_kernel(["a", "a", "b"] * 4)
    gp = diagnose.TaskGP(task, prior, 0.5 * k, 0.1, 1e-5)
    feats = gp.encode(task.patches)
    mean, std = gp.predict(feats[[3, 2]], None, None, feats[[0]], None, None, task.volume[[0]])
    r = (task.volume[0] - prior[0]) / 1e-5
    # scoop 3 shares scoop 0's material: posterior of a 1-point GP; scoop 2 does not: the prior.
    assert mean[0] == pytest.approx(prior[3] + 1e-5 * 0.5 / 0.6 * r)
    assert std[0] == pytest.approx(1e-5 * np.sqrt(0.5 - 0.25 / 0.6 + 0.1))
    assert mean[1] == pytest.approx(prior[2]) and std[1] == pytest.approx(1e-5 * np.sqrt(0.6))


def test_material_oracle_fit_recovers_the_group_variance():
    # per terrain two materials, each with its own offset and its own trend over depth; noise 0.3
    rng = np.random.default_rng(0)
    inputs, labels, residuals = [], [], []
    for _ in range(20):
        depth, stiff = rng.uniform(0.01, 0.1, 30), rng.integers(0, 2, 30).astype(float)
        lab = ["a" if i % 2 else "b" for i in range(30)]
        level = {m: rng.normal(0, 1.0) for m in "ab"}
        slope = {m: rng.normal(0, 10.0) for m in "ab"}
        r = np.array(
            [level[m] + slope[m] * (d - 0.05) for m, d in zip(lab, depth, strict=True)]
        ) + rng.normal(0, 0.3, 30)
        inputs.append(np.column_stack([depth, stiff]))
        labels.append(lab)
        residuals.append(r)
    ls, sigma2, noise = diagnose.fit_material_oracle(inputs, labels, residuals)
    assert 0.4 < sigma2 < 3.0
    assert 0.05 < noise < 0.15
    # scoops of one material 1 cm apart in depth move together; of different materials not at all
    k = diagnose.material_oracle_kernel(
        ["a", "a", "b"], np.array([[0.05, 0], [0.06, 0], [0.05, 0]]), ls, sigma2
    )
    assert k[0, 1] > 0.7 * sigma2 and k[0, 2] == 0.0


def test_report_on_a_synthetic_database_where_residuals_follow_the_material(
    database, model_path, tmp_path, capsys
):
    out = tmp_path / "diag.json"
    assert (
        diagnose.main(
            [
                str(model_path),
                "--data",
                str(database / "test.parquet"),
                "--out",
                str(out),
                "--draws",
                "2",
                "--threads",
                "1",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    report = json.loads(out.read_text())
    assert "Headroom" in printed and "material-oracle" in printed
    policies = report["headroom"]["policies"]
    assert set(policies) == {"greedy", "model", *diagnose.ORACLE_POLICIES, *diagnose.REFEREE_POLICIES}
    assert "deepest-first" in printed and "random (expected)" in printed
    # The deep mean is wrong per material here, so knowing the material must pay, by UCB or greedily.
    assert policies["material-oracle"]["avg_attempts"] < policies["greedy"]["avg_attempts"]
    assert policies["material-oracle (mean)"]["avg_attempts"] < policies["greedy"]["avg_attempts"]
    tasks = load_tasks(database / "test.parquet", synthetic.SPEC)
    deployed = [t for t in tasks if not evaluate.deployment_excluded(t)]
    m = load_model(model_path)
    assert [r["attempts"] for r in policies["model"]["per_terrain"]] == [
        evaluate.deployment_attempts(m, t) for t in deployed
    ]
    # the referees: deepest-first is the trial of that fixed order, random its closed-form expectation
    for t, row, rnd in zip(
        deployed,
        policies["deepest-first"]["per_terrain"],
        policies["random (expected)"]["per_terrain"],
        strict=True,
    ):
        order = np.lexsort((-t.stiffness, -t.depth))  # deepest first, hard first at one depth
        first = int(np.flatnonzero(t.volume[order] >= evaluate.deployment_threshold(t))[0]) + 1
        assert row["attempts"] == first
        b = int(np.sum(t.volume >= evaluate.deployment_threshold(t)))
        assert rnd["attempts"] == pytest.approx((len(t) + 1) / (b + 1))
    for k in diagnose.CALIBRATION_SHOTS:
        c = report["calibration"][str(k)]
        assert c["mean_z2"] > 0 and 0 <= c["top5_within_2std"] <= 1
        assert c["target_mean_z2"] > 0 and 0 <= c["target_top5_within_2std"] <= c["target_within_2std"] + 0.5
    assert "each terrain's own volume mean +- 2 std holds" in printed
    moves = report["depth_vs_patch"]
    assert set(moves) == {t.name for t in tasks} and "What moves the deep mean" in printed
    for t in tasks:
        d = moves[t.name]
        assert d["patch_spread_cm3"] >= 0
        assert all(
            r is None or -1 <= r <= 1 for r in (d["rank_correlation_mean"], d["rank_correlation_depth"])
        )
    # the depth effect is the model's own prediction, deepest minus shallowest hard scoop
    t, n = tasks[0], len(tasks[0])
    lo, hi = (
        float(np.concatenate([x.depth for x in tasks]).min()),
        float(np.concatenate([x.depth for x in tasks]).max()),
    )
    f = m.encode(t.patches)
    none = np.zeros(0, dtype=np.int64)

    def at(depth: float) -> np.ndarray:
        hard = np.ones(n, dtype=np.uint8)
        return m.predict(f, np.full(n, depth), hard, f[:0], t.depth[none], t.stiffness[none], np.zeros(0))[0]

    assert moves[t.name]["depth_effect_cm3"] == pytest.approx(1e6 * float(np.mean(at(hi) - at(lo))))
    fit = report["deep_mean_fit"]
    assert fit["all"]["scoops"] == sum(len(t) for t in tasks)
    assert {"Rock", "Slate", "Cardboard Sheet"} <= set(fit)
    kern = report["kernel"]
    assert sum(b["pairs"] for b in kern["co_movement_vs_similarity"]) == sum(
        len(t) * (len(t) - 1) // 2 for t in tasks
    )
    assert kern["within_terrain"]["pairs_different"] > 0


def test_published_schema_leaves_the_oracles_out(database, model_path, capsys):
    assert (
        diagnose.main(
            [str(model_path), "--data", str(database / "published.parquet"), "--draws", "1", "--threads", "1"]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "oracles left out: the database lacks scoop_material, tray_x/tray_y" in printed
    assert "material-oracle" not in printed


@pytest.mark.parametrize(
    "argv",
    [["--draws", "0"], ["--draws", "x"], ["--threads", "100"], ["--seed", "-1"]],
)
def test_bad_arguments_exit_2_with_one_sentence(database, model_path, argv, capsys):
    with pytest.raises(SystemExit) as exc:
        diagnose.main([str(model_path), "--data", str(database / "test.parquet"), *argv])
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def test_missing_model_or_data_is_exit_2(database, model_path, tmp_path, capsys):
    assert diagnose.main([str(tmp_path / "nope"), "--data", str(database / "test.parquet")]) == 2
    assert "scoop_diagnose: model" in capsys.readouterr().err
    assert diagnose.main([str(model_path), "--data", str(tmp_path / "none")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_trial_ranks_follow_the_table_ii_protocol():
    task = synthetic.synth_tasks(TEST_PLANS[:1], n=12, seed=0)[0]
    # A prior that orders the scoops from the smallest volume up: greedy tries the 7 below B
    # first, so the best B-reaching action (the 5th largest) sits at rank 8 - k after k scoops.
    greedy = diagnose.TaskGP(task, -task.volume, np.zeros((12, 12)), 1.0, 1e-5, adaptive=False)
    attempts, ranks = diagnose.trial(greedy, task)
    assert attempts == 8 == evaluate.deployment_attempts(greedy, task)
    assert ranks == {"0": 8, "1": 7, "3": 5, "5": 3, "10": None}


def test_residuals_of_a_sqrt_target_model_are_in_units_of_the_volume_std():
    from types import SimpleNamespace

    from scoop_model.features import InputScaling

    tasks = [SimpleNamespace(volume=np.array([0.0, 2e-5, 4e-5])), SimpleNamespace(volume=np.array([6e-5]))]
    sqrt_model = SimpleNamespace(
        module=SimpleNamespace(
            scaling=InputScaling(volume_mean=1e-3, volume_std=2e-3, volume_transform="sqrt")
        )
    )
    assert diagnose.residual_scale(sqrt_model, tasks) == pytest.approx(np.std([0.0, 2e-5, 4e-5, 6e-5]))
    plain = SimpleNamespace(module=SimpleNamespace(scaling=InputScaling(volume_mean=1e-5, volume_std=3e-5)))
    assert diagnose.residual_scale(plain, tasks) == pytest.approx(3e-5)


class _Terrain:
    """The fields of a Task that calibration reads."""

    def __init__(self, volume: np.ndarray) -> None:
        self.name, self.terrain_id, self.volume = "t", 0, volume
        self.depth, self.stiffness = np.full(len(volume), 0.05), np.zeros(len(volume), dtype=int)

    def __len__(self) -> int:
        return len(self.volume)


class _Exact:
    """Predicts each query scoop's own standardised target (features = row numbers), tiny variance."""

    def __init__(self, terrain: _Terrain) -> None:
        self.module = types.SimpleNamespace(scaling=InputScaling(volume_transform="sqrt", volume_std=1e-2))
        self.terrain = terrain

    def predict_target(self, f_q, *_):
        rows = np.asarray(f_q).astype(int)
        return self.module.scaling.to_target(self.terrain.volume[rows]), np.full(len(rows), 1e-6)


def test_calibration_on_the_target_agrees_with_the_m3_figures_and_the_marginal_reference():
    """A model that knows each scoop: target z^2 ~0, every scoop within 2 std, in m^3 too (the
    same Gaussian's moments). The terrain-marginal reference: 5 stones among 95 near-empty
    scoops lie 4.4 std above the terrain's mean, none within 2 std."""
    volume = np.concatenate([np.full(95, 1e-6), np.full(5, 3e-4)]) * np.random.default_rng(0).uniform(
        0.9, 1.1, 100
    )
    terrain = _Terrain(volume)
    out = diagnose.calibration(_Exact(terrain), [terrain], [np.arange(100.0)], draws=2, seed=0)
    for k in diagnose.CALIBRATION_SHOTS:
        c = out[str(k)]
        assert c["target_mean_z2"] < 1e-3 and c["target_within_2std"] == 1.0
        assert c["target_top5_within_2std"] == 1.0 and c["top5_within_2std"] == 1.0
    assert out["terrain_marginal"] == {"top5_within_2std": 0.0, "terrains": 1}

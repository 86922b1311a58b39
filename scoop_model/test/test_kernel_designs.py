"""CoDeGa's kernel designs: the deployed kernel reads features of the weights its training read;
the fold-average kernel; the held-out calibration of outputscale and noise; its figures in
scoop_evaluate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from scoop_model import codega, evaluate
from scoop_model.config import CHOICES, TrainConfig
from scoop_model.deep_gp import RBFGP, DeepGP, MeanOnly
from scoop_model.errors import ModelError
from scoop_model.features import Architecture, InputScaling
from scoop_model.model_io import LoadedModel, load_model, save_model
from scoop_model.scoring import Scorer, ScoreRequest
from scoop_model.train import parser, scaling_for


def gp_residual_tasks(
    model: DeepGP, truth: RBFGP, gen: torch.Generator, tasks: int, n: int, with_prior: bool = False
) -> list:
    """``tasks`` residual tasks of ``n`` scoops whose residuals are drawn from ``truth`` on the
    model's kernel-head latents of random features; ``with_prior``: a fold mean around 1 as well."""
    out = []
    for i in range(tasks):
        feats = torch.randn(n, 64, generator=gen).abs()
        actions = torch.randn(n, 2, generator=gen)
        with torch.no_grad():
            cov = truth.train_covariance(model.kernel_head(feats, actions))
        r = torch.linalg.cholesky(cov) @ torch.randn(n, generator=gen, dtype=torch.float64)
        prior = 1.0 + 0.5 * torch.randn(n, generator=gen, dtype=torch.float64) if with_prior else None
        out.append(codega.ResidualTask(f"t{i}", 0, feats, feats, actions, r, prior))
    return out


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """One torch thread here whatever earlier tests set (scoop_train --threads changes it): the
    CPU kernels' rounding may depend on the count, and the bit-for-bit claim is about weights;
    many small GP steps on two threads of a loaded machine are also very slow."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module", params=CHOICES["kernel_design"])
def trained_design(request, train_tasks, tmp_path_factory):
    """(design, the residual tasks its kernel head was trained on, the saved and reloaded model)."""
    seen: list = []
    original = codega.fit_kernel

    def recording(model, residuals, cfg, desc="kernel"):
        seen.extend(residuals)
        return original(model, residuals, cfg, desc)

    cfg = TrainConfig(
        seed=0, progress=False, max_epochs_mean=1, max_epochs_kernel=1, kernel_design=request.param
    )
    tasks = train_tasks[:10]
    codega.fit_kernel = recording
    try:
        module, report = codega.train_codega(tasks, cfg, Architecture(), scaling_for(tasks))
    finally:
        codega.fit_kernel = original
    assert report["kernel_design"] == request.param
    path = tmp_path_factory.mktemp(request.param) / "codega"
    save_model(module, "codega", path, {"spec": {}}, {"report": {}})
    return request.param, seen, load_model(path)


def test_the_deployed_kernel_reads_the_features_it_was_trained_on(trained_design, train_tasks):
    """At scoring time (Scorer, saved model) the kernel head's inputs, for query and support
    patches, equal bit for bit the frozen features its training used for the same patches."""
    design, residuals, loaded = trained_design
    folds = loaded.module.arch.kernel_folds
    assert folds == (0 if design == "final" else 4)
    fed: list[torch.Tensor] = []
    head = loaded.module.kernel_head
    plain, indexed = head.forward, head.forward_indexed

    def record_plain(features, actions):
        fed.append(features.clone())
        return plain(features, actions)

    def record_indexed(features, index, actions):
        fed.append(features.clone())
        return indexed(features, index, actions)

    head.forward, head.forward_indexed = record_plain, record_indexed
    scorer = Scorer({"m": loaded}, "m")
    by_name = {t.name: t for t in train_tasks}
    checked = 0
    try:
        for t in train_tasks[:10]:
            n = len(t)
            fed.clear()
            scorer.score(
                ScoreRequest(
                    np.arange(n), t.depth, t.stiffness, t.patches, "m", "", t.patches[:7], t.depth[:7],
                    t.stiffness[:7], t.volume[:7],
                )
            )  # fmt: skip
            groups = max(folds, 1)
            assert len(fed) == 2 * groups  # query groups, then support groups
            for rt in (r for r in residuals if r.name == t.name):
                g = rt.fold if folds else 0
                assert torch.equal(fed[g], rt.features), (design, t.name, rt.fold)
                assert torch.equal(fed[groups + g], rt.features[:7])
                checked += 1
    finally:
        del head.forward, head.forward_indexed
    assert checked >= 5 and set(by_name) >= {r.name for r in residuals}


def test_fold_average_kernel_is_the_mean_of_the_fold_kernels():
    gp = RBFGP()
    gp.covar.outputscale = 1.7
    gen = torch.Generator().manual_seed(3)
    a, b = torch.randn(3, 5, 4, generator=gen), torch.randn(3, 6, 4, generator=gen)
    expected = sum(gp.kernel(a[g], b[g]) for g in range(3)) / 3
    torch.testing.assert_close(gp.kernel(a, b), expected)
    assert torch.allclose(torch.diagonal(gp.kernel(a, a)), torch.tensor(1.7, dtype=torch.float64))
    # One group in 3-D is the single kernel.
    mean2, var2 = gp.posterior(a[0], b[0], torch.ones(6))
    mean3, var3 = gp.posterior(a[:1], b[:1], torch.ones(6))
    torch.testing.assert_close((mean2, var2), (mean3, var3))


def test_fold_average_model_keeps_k_extractors_and_saves_them(tmp_path):
    torch.manual_seed(0)
    arch = Architecture(kernel_folds=3)
    module = DeepGP(arch, InputScaling()).eval()
    for e in module.kernel_extractors:
        torch.nn.init.normal_(e.fc[1].weight)  # distinct extractors
    save_model(module, "codega", tmp_path / "m", {"spec": {}}, {})
    loaded = load_model(tmp_path / "m")
    patches = np.random.default_rng(0).uniform(0, 1, (9, 4, 32, 32)).astype(np.float32)
    feats = loaded.encode(patches)
    assert feats.shape == (9, 4 * arch.feature_dim)
    assert loaded.encode(patches[:0]).shape == (0, 4 * arch.feature_dim)
    blocks = loaded.module.kernel_features(feats)
    for e, block in zip(module.kernel_extractors, blocks, strict=True):
        with torch.no_grad():
            assert torch.equal(block, e(torch.as_tensor(patches)))
    assert loaded.module.latent(feats, torch.zeros(9, 2)).shape == (3, 9, arch.kernel_dim)


def test_calibration_recovers_outputscale_and_noise_on_held_out_tasks():
    """Residuals drawn from a GP with outputscale 2 and noise 0.3 on the head's latents:
    calibration from 0.5 / 0.1 gets within 25 % of both and lowers the NLL."""
    torch.manual_seed(0)
    model = DeepGP(Architecture(), InputScaling()).eval()
    truth = RBFGP()
    truth.covar.outputscale, truth.likelihood.noise = 2.0, 0.3
    truth.covar.base_kernel.lengthscale = model.gp.covar.base_kernel.lengthscale.detach()
    tasks = gp_residual_tasks(model, truth, torch.Generator().manual_seed(1), 20, 40)
    report = codega.calibrate_gp(model, tasks)
    assert report["after"]["nll"] < report["before"]["nll"]
    assert report["after"]["outputscale"] == pytest.approx(2.0, rel=0.25)
    assert report["after"]["noise"] == pytest.approx(0.3, rel=0.25)
    with pytest.raises(ModelError, match="calibration_fraction"):
        codega.calibrate_gp(model, [])


def test_calibration_terrains_are_a_seeded_share():
    class T:
        def __init__(self, i):
            self.terrain_id = i

    ts = [T(i) for i in range(20)]
    held = codega.calibration_terrains(ts, 0.2, 5)
    assert len(held) == 4 and held == codega.calibration_terrains(ts, 0.2, 5)
    assert codega.calibration_terrains(ts, 0.0, 5) == set()


def test_kernel_design_is_checked_and_offered_by_scoop_train():
    with pytest.raises(ModelError, match=r"kernel_design must be one of final \| fold-average, got 'mean'"):
        TrainConfig(kernel_design="mean")
    with pytest.raises(ModelError, match=r"calibration_fraction must be a number in \[0, 0.5\)"):
        TrainConfig(calibration_fraction=0.5)
    text = parser().format_help()
    assert "--kernel-design {final,fold-average}" in text and "--calibration-fraction" in text
    assert (
        "--volume-transform {none,sqrt}" in text and "--patience-mean" in text and "--patience-kernel" in text
    )
    assert parser().parse_args(["--method", "codega", "--data", "d", "--out", "o"]).kernel_design == (
        TrainConfig.kernel_design
    )


def test_evaluate_calibration_figures_follow_the_std(train_tasks):
    """z^2 scales as 1 / variance and the 2-std coverage of the 5 largest grows with the std."""
    torch.manual_seed(0)
    module = MeanOnly(Architecture(), scaling_for(train_tasks)).eval()
    model = LoadedModel("mean", "mean", {}, module)
    t = train_tasks[0]
    module.residual_var.fill_(1.0)
    wide = evaluate.prediction_errors(model, t, draws=3, seed=0)
    module.residual_var.fill_(0.25)
    narrow = evaluate.prediction_errors(model, t, draws=3, seed=0)
    for k in evaluate.SHOTS:
        np.testing.assert_allclose(narrow[k][:, 2], 4.0 * wide[k][:, 2])
        assert np.all(narrow[k][:, 3] <= wide[k][:, 3]) and np.all(
            (0 <= wide[k][:, 3]) & (wide[k][:, 3] <= 1)
        )
        np.testing.assert_array_equal(narrow[k][:, :2], wide[k][:, :2])


def test_sqrt_target_gives_volumes_back_in_m3_with_a_std_that_grows_with_the_volume():
    sc = InputScaling(volume_mean=5e-3, volume_std=2e-3, volume_transform="sqrt")
    vol = np.array([0.0, 1e-6, 4e-5, 2e-4])
    mean, std = sc.from_target(sc.to_target(vol), np.zeros(4))
    np.testing.assert_allclose(mean, vol, rtol=1e-12, atol=1e-18)
    assert np.all(std == 0)
    # Moment matching against samples of u^2, u ~ N(m, s^2) on the square-root scale.
    target, var = np.array([-1.0, 0.5, 2.0]), np.array([0.3, 0.3, 0.3])
    mean, std = sc.from_target(target, var)
    u = (target + np.sqrt(var) * np.random.default_rng(0).standard_normal((400000, 3))) * 2e-3 + 5e-3
    np.testing.assert_allclose(mean, (u**2).mean(0), rtol=0.01)
    np.testing.assert_allclose(std, (u**2).std(0), rtol=0.02)
    assert std[2] > std[1] > std[0]
    plain = InputScaling(volume_mean=5e-5, volume_std=2e-5)
    np.testing.assert_allclose(plain.from_target(np.array([1.0]), np.array([4.0])), ([7e-5], [4e-5]))
    with pytest.raises(ModelError, match=r"volume_transform must be one of none \| sqrt, got 'log'"):
        InputScaling(volume_transform="log")


def test_scaling_for_standardises_the_transformed_volumes(train_tasks):
    sc = scaling_for(train_tasks, "sqrt")
    target = np.concatenate([sc.to_target(t.volume) for t in train_tasks])
    assert sc.volume_transform == "sqrt"
    assert abs(target.mean()) < 1e-9 and target.std() == pytest.approx(1.0)


def test_match_spread_brings_held_out_z2_to_one_and_keeps_the_posterior_mean():
    """Residuals from a GP with outputscale 2 and noise 0.3; the model starts at 0.5 / 0.075 (the
    right ratio, 4x too narrow): afterwards z^2 is near 1 at 0 and 10 shots, also on tasks it was
    not fitted on, and the outputscale / noise ratio (so the posterior mean) is unchanged."""
    torch.manual_seed(0)
    model = DeepGP(Architecture(), InputScaling()).eval()
    with torch.no_grad():  # scoops of a task correlate ~0.4 on average (not one shared offset)
        model.gp.covar.base_kernel.lengthscale = 0.2 * model.gp.covar.base_kernel.lengthscale
    truth = RBFGP()
    truth.covar.outputscale, truth.likelihood.noise = 2.0, 0.3
    truth.covar.base_kernel.lengthscale = model.gp.covar.base_kernel.lengthscale.detach()
    gen = torch.Generator().manual_seed(2)
    fit, held = gp_residual_tasks(model, truth, gen, 20, 60), gp_residual_tasks(model, truth, gen, 20, 60)
    model.gp.covar.outputscale, model.gp.likelihood.noise = 0.5, 0.075
    report = codega.match_spread(model, fit)
    assert report["before"]["z2"]["0"] > 3.0
    assert report["factor"] == pytest.approx(4.0, rel=0.3)
    for k in ("0", "10"):
        assert report["after"]["z2"][k] == pytest.approx(1.0, abs=0.2)
    after = report["after"]
    assert after["outputscale"] / after["noise"] == pytest.approx(0.5 / 0.075)
    with torch.no_grad():
        corr = [
            (model.gp.kernel(z, z) / model.gp.outputscale).numpy()
            for z in (model.kernel_head(t.features, t.actions) for t in held)
        ]
    rng = np.random.default_rng(9)
    splits = [
        [(k, p[:k], p[k:]) for p in (rng.permutation(60) for _ in range(4)) for k in (0, 10)] for _ in held
    ]
    z2 = codega.held_out_z2(
        corr, [t.residual.numpy() for t in held], float(model.gp.outputscale), float(model.gp.noise), splits
    )
    assert 0.7 < z2[0] < 1.4 and 0.7 < z2[10] < 1.4
    with pytest.raises(ModelError, match="calibration_fraction"):
        codega.match_spread(model, [])


def test_the_kernel_head_early_stops_by_its_own_patience_not_the_baselines():
    # pure-noise residuals: the training NLL stops improving at once, so the epochs run are the
    # patience read plus the few before the best
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(2)
    tasks = [
        codega.ResidualTask(
            f"t{i}",
            0,
            torch.randn(20, 64, generator=gen).abs(),
            torch.randn(20, 64, generator=gen).abs(),
            torch.randn(20, 2, generator=gen),
            torch.randn(20, generator=gen, dtype=torch.float64),
        )
        for i in range(4)
    ]

    def epochs(**kw) -> int:
        model = DeepGP(Architecture(), InputScaling())
        cfg = TrainConfig(max_epochs_kernel=40, progress=False, **kw)
        return codega.fit_kernel(model, tasks, cfg)["epochs"]

    short, long_ = epochs(patience_kernel=2, patience=30), epochs(patience_kernel=30, patience=2)
    assert short < long_ and long_ >= 30


def test_match_spread_in_volume_brings_the_m3_z2_to_one():
    """A sqrt-target model: residuals from a GP with outputscale 2 and noise 0.3 around a fold mean,
    the model 4x too narrow. ``z2-volume`` picks the factor on the m^3 z^2 that deployment's mean
    and std give (not a plain scaling of the target's), brings that z^2 near 1 at 0 and 10 shots,
    keeps the posterior mean, and needs the tasks' fold means."""
    torch.manual_seed(0)
    scaling = InputScaling(volume_transform="sqrt", volume_mean=8e-3, volume_std=3e-3)
    model = DeepGP(Architecture(), scaling).eval()
    with torch.no_grad():
        model.gp.covar.base_kernel.lengthscale = 0.2 * model.gp.covar.base_kernel.lengthscale
    truth = RBFGP()
    truth.covar.outputscale, truth.likelihood.noise = 2.0, 0.3
    truth.covar.base_kernel.lengthscale = model.gp.covar.base_kernel.lengthscale.detach()
    tasks = gp_residual_tasks(model, truth, torch.Generator().manual_seed(4), 20, 60, with_prior=True)
    model.gp.covar.outputscale, model.gp.likelihood.noise = 0.5, 0.075
    report = codega.match_spread(model, tasks, space="volume")
    assert report["space"] == "volume" and report["before"]["z2"]["0"] > 2.0
    after = report["after"]
    assert math.exp(np.mean([math.log(v) for v in after["z2"].values()])) == pytest.approx(1.0, abs=0.1)
    assert after["outputscale"] / after["noise"] == pytest.approx(0.5 / 0.075)
    target = DeepGP(Architecture(), scaling).eval()
    target.load_state_dict(model.state_dict())
    target.gp.covar.outputscale, target.gp.likelihood.noise = 0.5, 0.075
    assert codega.match_spread(target, tasks)["factor"] != pytest.approx(report["factor"], rel=0.05)
    no_prior = [dataclasses.replace(t, prior=None) for t in tasks]
    with pytest.raises(ModelError, match="fold means"):
        codega.match_spread(model, no_prior, space="volume")

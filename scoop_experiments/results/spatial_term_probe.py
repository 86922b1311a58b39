"""Probe: CoDeGa with a spatial term in its deployed kernel, measured before it is built in.

    python scoop_experiments/results/spatial_term_probe.py fit OFFLINE_DB
    python scoop_experiments/results/spatial_term_probe.py table2 TEST_DB S2 LS
    python scoop_experiments/results/spatial_term_probe.py closed-loop OUT S2 LS [scoop_closed_loop args]

The shipped kernel compares scoops by how their patches look; two scoops into the same ground
look different once the first has dug it. The probe adds ``S2 * exp(-|p - p'|^2 / (2 LS^2))``
to the deep kernel (normalised target units; ``p`` = the patch centre in the tray frame,
``PatchSpec.centre_ahead_m`` ahead of the start along the drag), with no other change: the
deep mean, the deep kernel and the noise stay the model's own.

``fit``: the summed marginal likelihood of the default model's offline residuals (the deep
kernel fixed) on a grid of (S2, LS): what meta-training would pick for the term.
``table2``: Table II (recorded actions) of the default model on TEST_DB, shipped and with the term.
``closed-loop``: ``scoop_closed_loop --policies codega-ucb --workers 1`` with the term (S2 = 0
runs the shipped model; on plan seed 0 it reproduces the committed CoDeGa-UCB row exactly).
Copy a committed run's ``terrain_XX/b.json`` files into ``OUT.trials/`` first to skip B.

The term is added by replacing ``DeepGP.predict`` and ``SimPorts.score`` / ``execute`` in this
process only (the support's locations are the executed scoops' patch centres): a measurement,
not the shipped model, whose ScoreActions request carries no locations yet.
"""

from __future__ import annotations

import sys

import numpy as np
import torch

import scoop_experiments.sim_ports as sim_ports
import scoop_model.deep_gp as deep_gp
from scoop_perception.patches import PatchSpec

AHEAD_M = PatchSpec().centre_ahead_m


def centre(x, y, yaw) -> np.ndarray:
    """(..., 2) patch centres (tray frame, m) of starts x, y (m) with drag direction yaw (rad)."""
    return np.stack([x + AHEAD_M * np.cos(yaw), y + AHEAD_M * np.sin(yaw)], -1)


def spatial(a: torch.Tensor, b: torch.Tensor, s2: float, ls: float) -> torch.Tensor:
    """(A, 2), (B, 2) locations -> (A, B) s2 * RBF(ls), float64."""
    return s2 * torch.exp(-0.5 * ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1) / ls**2)


def posterior(module, f_q, a_q, f_s, a_s, y_s, p_q, p_s, s2: float, ls: float, index_q=None):
    """The deep GP's predictive mean and variance (normalised target, float64) with the term
    added to its kernel: ``DeepGP.predict``'s algebra on the summed kernel. p_q: (N, 2), or (P, 2)
    with ``index_q``; p_s: (S, 2), S >= 1."""
    m_q = module.mean(f_q, a_q, index_q).to(torch.float64)
    z_q, z_s = module.latent(f_q, a_q, index_q), module.latent(f_s, a_s)
    r_s = y_s.to(torch.float64) - module.mean(f_s, a_s).to(torch.float64)
    p_q = p_q if index_q is None else p_q[index_q]
    chol = torch.linalg.cholesky(module.gp.train_covariance(z_s) + spatial(p_s, p_s, s2, ls))
    k_qs = module.gp.kernel(z_q, z_s) + spatial(p_q, p_s, s2, ls)
    alpha = torch.cholesky_solve(r_s[:, None], chol)[:, 0]
    v = torch.linalg.solve_triangular(chol, k_qs.T, upper=False)
    var = (module.gp.outputscale + s2 - (v * v).sum(0)).clamp_min(1e-12)
    return m_q + k_qs @ alpha, var + module.gp.noise


def fit(db: str) -> None:
    from scoop_model.dataset import load_tasks, spec_from_json
    from scoop_model.diagnose import spatial_location
    from scoop_model.model_io import load_model
    from scoop_model.scoring_node import default_model_path

    torch.set_grad_enabled(False)
    model = load_model(default_model_path())
    spec = spec_from_json(model.header["patch"]["spec"])
    m = model.module
    data = []
    for t in load_tasks(db, spec):
        f = model.encode(t.patches)
        a = model.actions(t.depth, t.stiffness)
        r = torch.as_tensor(m.scaling.to_target(t.volume)).to(torch.float64) - m.mean(f, a).to(torch.float64)
        p = torch.as_tensor(spatial_location(t, spec.centre_ahead_m), dtype=torch.float64)
        data.append((m.gp.kernel(m.latent(f, a), m.latent(f, a)), p, r))
    noise = float(m.gp.noise)
    print(f"{len(data)} terrains; deep kernel outputscale {float(m.gp.outputscale):.3f}, noise {noise:.3f}")

    def nll(s2: float, ls: float) -> float:
        total, n = 0.0, 0
        for k, p, r in data:
            c = k + spatial(p, p, s2, ls) + noise * torch.eye(len(r), dtype=torch.float64)
            chol = torch.linalg.cholesky(c)
            alpha = torch.cholesky_solve(r[:, None], chol)[:, 0]
            total += float(
                0.5 * r @ alpha + torch.log(torch.diagonal(chol)).sum() + 0.5 * len(r) * np.log(2 * np.pi)
            )
            n += len(r)
        return total / n

    print(f"no spatial term: NLL per scoop {nll(0.0, 1.0):.4f}")
    grid_s2 = (0.02, 0.05, 0.1, 0.2, 0.4)
    print("LS \\ S2 " + " ".join(f"{s:7g}" for s in grid_s2))
    for ls in (0.02, 0.045, 0.09, 0.13, 0.2, 0.3, 1.0):
        print(f"{ls:7g} " + " ".join(f"{nll(s2, ls):7.4f}" for s2 in grid_s2))


def table2(db: str, s2: float, ls: float) -> None:
    from scoop_model.dataset import load_tasks, spec_from_json
    from scoop_model.diagnose import spatial_location
    from scoop_model.evaluate import deployment_attempts, deployment_excluded
    from scoop_model.model_io import load_model
    from scoop_model.scoring_node import default_model_path

    torch.set_grad_enabled(False)
    model = load_model(default_model_path())
    spec = spec_from_json(model.header["patch"]["spec"])
    m = model.module

    class OnTask:
        """The default model on one task's recorded scoops, with the term over their patch centres."""

        adaptive = True

        def __init__(self, task, s2: float) -> None:
            self.f = model.encode(task.patches)
            self.p = torch.as_tensor(spatial_location(task, spec.centre_ahead_m), dtype=torch.float64)
            self.s2 = s2

        def encode(self, patches):
            return np.arange(len(patches))

        def predict(self, q, depth_q, stiff_q, s, depth_s, stiff_s, volume_s):
            q, s = torch.as_tensor(q), torch.as_tensor(s)
            if self.s2 <= 0 or len(s) == 0:
                return model.predict(self.f[q], depth_q, stiff_q, self.f[s], depth_s, stiff_s, volume_s)
            y_s = torch.as_tensor(m.scaling.to_target(volume_s))
            a_q, a_s = model.actions(depth_q, stiff_q), model.actions(depth_s, stiff_s)
            mean, var = posterior(m, self.f[q], a_q, self.f[s], a_s, y_s, self.p[q], self.p[s], self.s2, ls)
            return m.scaling.from_target(mean.numpy(), var.numpy())

    tasks = [t for t in load_tasks(db, spec) if not deployment_excluded(t)]
    shipped = [deployment_attempts(OnTask(t, 0.0), t) for t in tasks]
    term = [deployment_attempts(OnTask(t, s2), t) for t in tasks]
    print(f"{len(tasks)} terrains; shipped {np.mean(shipped):.2f} attempts {shipped}")
    print(
        f"S2 {s2:g} LS {ls:g}: {np.mean(term):.2f} attempts ({np.mean(term) / np.mean(shipped):.2f}x) {term}"
    )


def closed_loop(out: str, s2: float, ls: float, args: list[str]) -> int:
    from scoop_experiments import closed_loop as cl

    ctx: dict[str, np.ndarray] = {}
    score, execute, predict = sim_ports.SimPorts.score, sim_ports.SimPorts.execute, deep_gp.DeepGP.predict

    def score_with_locations(self, observation, patches, grid, support):
        done = getattr(self, "_centres", [])
        if len(support) != len(done):  # every executed scoop of the closed loop is a support sample
            raise RuntimeError(f"{len(support)} support samples but {len(done)} executed scoops")
        ctx["query"] = centre(grid.start_x, grid.start_y, grid.start_yaw)  # (P, 2), one per patch
        ctx["support"] = np.asarray(done, dtype=np.float64).reshape(-1, 2)
        try:
            return score(self, observation, patches, grid, support)
        finally:
            ctx.clear()

    def execute_and_keep_location(self, plan, action):
        report = execute(self, plan, action)
        if report.ok:
            self._centres = [*getattr(self, "_centres", []), centre(action.x, action.y, action.yaw)]
        return report

    def predict_with_spatial_term(self, features_q, actions_q, features_s, actions_s, y_s, index_q=None):
        if s2 <= 0 or "query" not in ctx or features_s.shape[0] == 0:
            return predict(self, features_q, actions_q, features_s, actions_s, y_s, index_q)
        p_q = torch.as_tensor(ctx["query"], dtype=torch.float64)
        p_s = torch.as_tensor(ctx["support"], dtype=torch.float64)
        return posterior(self, features_q, actions_q, features_s, actions_s, y_s, p_q, p_s, s2, ls, index_q)

    sim_ports.SimPorts.score = score_with_locations
    sim_ports.SimPorts.execute = execute_and_keep_location
    deep_gp.DeepGP.predict = predict_with_spatial_term
    return cl.main(["--policies", "codega-ucb", "--workers", "1", "--out", out, *args])


def _term(s2: str, ls: str) -> tuple[float, float]:
    """S2 >= 0 and LS > 0 from the command line; SystemExit(2) with the usage otherwise."""
    try:
        term = float(s2), float(ls)
    except ValueError:
        term = (-1.0, -1.0)
    if not (np.isfinite(term).all() and term[0] >= 0.0 and term[1] > 0.0):
        print(f"S2 {s2!r} and LS {ls!r}: give numbers, S2 >= 0 and LS > 0 (m)\n{__doc__}", file=sys.stderr)
        sys.exit(2)
    return term


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "fit":
        fit(sys.argv[2])
    elif len(sys.argv) == 5 and sys.argv[1] == "table2":
        table2(sys.argv[2], *_term(sys.argv[3], sys.argv[4]))
    elif len(sys.argv) >= 5 and sys.argv[1] == "closed-loop":
        sys.exit(closed_loop(sys.argv[2], *_term(sys.argv[3], sys.argv[4]), sys.argv[5:]))
    else:
        print(__doc__)
        sys.exit(2)

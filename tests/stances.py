"""Seeded stance generators and pure-numpy certificate checks shared by the tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAPER = json.loads((ROOT / "examples" / "paper_stance.json").read_text())
#: Two vertical walls facing each other (the viewer's example): R~ is unbounded.
CHIMNEY = {
    "contacts": [
        {"position": [-0.5, -0.15, 0.0], "normal": [1, 0, 0]},
        {"position": [-0.5, 0.15, 0.4], "normal": [1, 0, 0]},
        {"position": [0.5, -0.1, 0.2], "normal": [-1, 0, 0]},
        {"position": [0.5, 0.2, 0.6], "normal": [-1, 0, 0]},
    ],
    "mu": 1.0,
}


def tilted_normal(rng: np.random.Generator, max_tilt_deg: float) -> np.ndarray:
    tilt = np.radians(rng.uniform(0, max_tilt_deg))
    az = rng.uniform(0, 2 * np.pi)
    return np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])


def random_stance(rng: np.random.Generator, k: int = 3, max_tilt_deg: float = 40.0, mu=(0.1, 1.0),
                  offset_scale: float = 1.0) -> dict:
    """A random stance: contacts around a random centre, random heights, tilted normals."""
    centre = rng.normal(size=2) * offset_scale
    ang = np.sort(rng.uniform(0, 2 * np.pi, size=k))
    radius = rng.uniform(0.3, 1.0, size=k)
    pts = np.column_stack([centre[0] + radius * np.cos(ang), centre[1] + radius * np.sin(ang),
                           rng.uniform(-0.3, 0.3, size=k)])
    return {
        "contacts": [
            {"position": p.tolist(), "normal": tilted_normal(rng, max_tilt_deg).tolist(), "mu": float(rng.uniform(*mu))}
            for p in pts
        ]
    }


def check_certificate(stance, com, forces, tol=1e-6):
    """Equilibrium and cone residuals of forces at a COM, in plain numpy (no solver code).

    Residuals are measured against the largest of the weight and the forces: a solver balances
    to a relative accuracy, and a COM far outside the contacts (a region tens of stance sizes
    wide when some mu is large) is held by forces of many weights, the moments by their lever
    arms (the COM's included).
    """
    x = np.asarray(stance.positions)
    f = np.asarray(forces)
    w = stance.weight
    force_res = np.abs(f.sum(axis=0) - np.array([0.0, 0.0, w])).max()
    moment = np.cross(x, f).sum(axis=0)
    moment_res = np.abs(moment - w * np.array([com[1], -com[0], 0.0])).max()
    fn = np.einsum("ij,ij->i", f, stance.normals)
    ft = np.linalg.norm(f - fn[:, None] * stance.normals, axis=1)
    cone_res = np.max(ft - stance.mu * fn)
    big = max(w, float(np.abs(f).max()))
    scale = big * max(1.0, np.abs(x).max(), float(np.abs(np.asarray(com, dtype=float)).max()))
    assert force_res <= tol * big, f"force balance residual {force_res}"
    assert moment_res <= tol * scale, f"moment balance residual {moment_res}"
    assert cone_res <= tol * big, f"cone violation {cone_res}"
    assert np.all(fn >= -tol * big), f"pulling contact: f.n = {fn}"


#: Five walls (horizontal normals), mu 0.001, a millimetre apart (from bench/fuzz.py, seed 20): friction
#: holds the body only far off to one side, R~ a thin wedge starting 70 stance diameters away.
FAR_WALLS = {"contacts": [{"position": p, "normal": n} for p, n in [
    ([0.0004674, 0.0001089, 0.000139], [-0.354927, 0.934894, 0.0]),
    ([0.0004057, 0.0008251, -0.0001366], [0.988864, 0.148824, 0.0]),
    ([0.0002081, 0.00061, -2.68e-05], [0.806545, -0.591173, 0.0]),
    ([4.16e-05, 0.0003779, 0.0002653], [-0.834538, -0.550951, 0.0]),
    ([0.0006447, -0.0001989, 0.0002335], [0.338335, -0.941026, 0.0])]], "mu": 0.001}


def missing_box_solver() -> type:
    """A :class:`~solver.socp.SupportSolver` whose clip-box queries are all infeasible: a box that never meets R~."""
    from solver.socp import SupportSolver, SupportStatus

    class MissingBox(SupportSolver):
        def solve_angle(self, theta):
            if self.box is not None:
                self.solves += 1
                return SupportStatus.INFEASIBLE, None, None
            return super().solve_angle(theta)

    return MissingBox

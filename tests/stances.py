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

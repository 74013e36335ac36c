"""Making the particles of a scenario: placing its groups and sources (through the core's
placement) and their masses. The one module besides :mod:`partflow.simulation` that calls the
core for the scenario layer (:mod:`partflow.scenario` itself only reads and checks files)."""

from __future__ import annotations

import numpy as np

from . import _core
from .scenario import Scenario, ScenarioError, check_explicit, radius_range

__all__ = ["build", "masses", "per_particle", "radius_range"]


def build(sc: Scenario):
    """Positions ``[n, 3]``, velocities ``[n, 3]``, radii ``[n]``, masses ``[n]`` of all
    groups in file order; generated groups are placed after (and around) every explicit
    particle. Raises :class:`ScenarioError` on overlaps or impossible packings. The
    material of each particle is :meth:`Scenario.particle_materials`."""
    d = sc.data
    dom = d["domain"]
    groups = d["particles"]
    explicit = {}
    for gi, g in enumerate(groups):
        if "positions" in g:
            pos = np.asarray(g["positions"], dtype=float)
            n = len(pos)
            vel = np.asarray(g.get("velocities", [[0.0, 0.0, 0.0]] * n), dtype=float)
            rad = per_particle(g["radius"], n)
            mass = masses(g, rad)
            explicit[gi] = (pos, vel, rad, mass)
    check_explicit(explicit, groups, dom)
    ex_pos = np.concatenate([e[0] for e in explicit.values()]) if explicit else np.zeros((0, 3))
    ex_rad = np.concatenate([e[2] for e in explicit.values()]) if explicit else np.zeros(0)
    parts = []
    placed_pos, placed_rad = [ex_pos], [ex_rad]
    for gi, g in enumerate(groups):
        if gi in explicit:
            parts.append(explicit[gi])
            continue
        rmin, rmax = radius_range(g["radius"])
        try:
            pos, r, vel = _core.place_group(
                f"particles[{gi}]",
                d["run"]["seed"],
                gi,
                g["count"],
                g["region"]["lower"],
                g["region"]["upper"],
                rmin,
                rmax,
                g["velocity"],
                g["velocity_spread"],
                dom["lower"],
                dom["upper"],
                dom["periodic"],
                np.ascontiguousarray(np.concatenate(placed_pos)),
                np.concatenate(placed_rad),
                g["arrangement"] == "lattice",
                walls=sc.wall_args(),
            )
        except ValueError as e:
            raise ScenarioError(str(e)) from None
        placed_pos.append(pos)
        placed_rad.append(r)
        parts.append((pos, vel, r, masses(g, r)))
    if not parts:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    if len(parts) == 1:  # no copy of a million-particle group
        pos, vel, rad, mass = parts[0]
        return np.ascontiguousarray(pos), np.ascontiguousarray(vel), np.asarray(rad, dtype=float), np.asarray(mass, dtype=float)
    pos = np.ascontiguousarray(np.concatenate([p[0] for p in parts]))
    vel = np.ascontiguousarray(np.concatenate([p[1] for p in parts]))
    rad = np.concatenate([p[2] for p in parts])
    mass = np.concatenate([p[3] for p in parts])
    return pos, vel, rad, mass


def per_particle(value, n):
    """``value`` (one number or one per particle) as ``n`` floats."""
    if isinstance(value, list):
        return np.asarray(value, dtype=float)
    return np.full(n, float(value))


def masses(g, rad):
    """Masses of the spheres of radii ``rad`` of group (or source) ``g``: its ``mass``, or
    its ``density`` times the volume (the core's formula, as for generated groups)."""
    if "mass" in g:
        return per_particle(g["mass"], len(rad))
    return _core.sphere_masses(float(g["density"]), np.ascontiguousarray(rad, dtype=float))

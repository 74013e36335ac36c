"""What a run records and how: the output columns (a public contract: extend, never rename),
the interruption a signal raises, the scenario digest checkpoints carry, the summary. Shared by
:mod:`partflow.simulation` and :mod:`partflow.runner`, which import it and not each other's
names (the runner never imports the simulation module)."""

from __future__ import annotations

import json
from pathlib import Path

#: Columns of ``series.csv``, in order (a public contract: extend, never rename).
SERIES_COLUMNS = (
    "time",
    "dt",
    "iterations",
    "kinetic_energy",
    "bulk_kinetic_energy",
    "relative_kinetic_energy",
    "granular_temperature",
    "potential_energy",
    "dissipated_energy",
    "momentum_x",
    "momentum_y",
    "momentum_z",
    "contacts",
    "dissipated_impact",
    "dissipated_friction",
    "correction_energy",
    "nearfield_energy",
    "total_energy",
    "added_energy",
    "wall_work",
    "discharged",
    "discharged_mass",
    "discharged_energy",
)
FINAL_COLUMNS = ("id", "x", "y", "z", "vx", "vy", "vz", "radius", "mass")
#: The last column of ``final.csv`` when the scenario has ``[[materials]]`` (the name).
MATERIAL_COLUMN = "material"


class Interrupted(Exception):
    """A run stopped by SIGINT or SIGTERM after writing its checkpoint; ``signum`` says which."""

    def __init__(self, signum: int, time: float):
        super().__init__(f"interrupted at t = {time:.6g}")
        self.signum = signum
        self.time = time


def digest(sc) -> str:
    """Identifies a scenario up to its end time (which `resume --t-end` may change)."""
    import copy

    try:
        # CPython's own SHA-256 (the same digest): hashlib loads OpenSSL first, 4-8 ms of
        # every run's start on this machine
        from _sha256 import sha256
    except ImportError:
        from hashlib import sha256

    d = copy.deepcopy(sc.data)
    d["run"].pop("t_end", None)
    return sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def write_row(writer, fh, r):
    writer.writerow([repr(r[c]) if isinstance(r[c], float) else r[c] for c in SERIES_COLUMNS])
    fh.flush()


def format_summary(s: dict) -> str:
    """The run summary as the CLI prints it."""
    e = s["energy"]
    lines = [
        f"particles            {s['particles']}",
        f"simulated time       {s['time']:.6g}",
        f"steps                {s['steps']} ({s['rejected_steps']} rejected)",
        f"mean iterations      {s['mean_iterations']:.3g} (contact sweeps per iteration {s['mean_contact_sweeps']:.3g})",
        f"contact solves       {s.get('contact_solves', 0)} ({s.get('contact_solves_capped', 0)} stopped at the cap of "
        f"{s.get('contact_sweep_cap', 20)} sweeps, {s.get('contact_sweeps_per_solve', 0):.3g} sweeps per solve)",
        f"wall time            {s['wall_time_s']:.3f} s",
        f"particle-steps/s     {s['particle_steps_per_s']:.4g}",
        "stages (s)           " + ", ".join(f"{k} {v:.3f}" for k, v in s["stage_s"].items()),
        f"energy initial       {e['initial']:.6e}",
        f"energy final         {e['final']:.6e} (kinetic + potential)",
        f"energy dissipated    {e['dissipated']:.6e} (impact {e['dissipated_impact']:.3e}, "
        f"friction {e['dissipated_friction']:.3e}, overlap correction −{e['overlap_correction']:.3e})",
        f"energy imbalance     {e['imbalance']:.3e}",
    ]
    if "discharged" in s:
        lines.insert(
            -1,
            f"walls and outlets    wall work {e['wall_work']:.6e}, discharged {s['discharged']} particles "
            f"({s['discharged_mass']:.6g} mass, {e['discharged']:.6e} energy)",
        )
    for k, v in s.get("similitude", {}).items():
        lines.append(f"similitude           {k} = {v:.4g}")
    return "\n".join(lines)


def write_summary(out: Path, s: dict) -> None:
    (Path(out) / "summary.json").write_text(json.dumps(s, indent=2))

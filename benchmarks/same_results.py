"""Do two builds of partflow give the same results? Byte for byte, on the scenes a refactoring
must not change.

    python benchmarks/same_results.py A_DIR B_DIR [--out FILE] [--full]

A_DIR and B_DIR each hold an importable ``partflow`` package with its compiled ``_core``
(``python/`` of a checkout with ``_core.abi3.so`` built by ``cargo build --release -p
partflow-py`` and copied in, as for ``benchmarks/ab.py``). Runs the built-in scenario, the
benchmark gas, the dense settling bed, the hopper, the drum and a scene of three materials
with each (the last two cut
short unless ``--full``), compares ``final.csv`` and ``series.csv`` byte for byte, and resumes
A's checkpoint with B (a checkpoint of an older format must still resume, to the same end as
B's straight run). Prints a Markdown table (and appends it to ``--out``); exits 1 on any
difference.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from dense import SCENARIO as DENSE  # noqa: E402
from run import SCENARIO as GAS  # noqa: E402

ROOT = HERE.parent


def scenes(full: bool) -> dict[str, tuple[str | None, list[str]]]:
    """name -> (scenario text or None for the built-in one, extra CLI arguments)."""
    no_files = ["--set", "output.formats=[]"]
    cut = [] if full else ["--set", "run.t_end=0.15"]
    return {
        "built-in": (None, no_files),
        "gas": (GAS.format(t_end=0.05, L=round((4000 / 0.3 * 4 / 3 * 3.141592653589793 * 0.125) ** (1 / 3), 6), n=4000), no_files),
        "dense bed": (DENSE, no_files),
        "hopper": (point_masses((ROOT / "examples/hopper/hopper.toml").read_text()), no_files + cut),
        "drum": (
            lined(point_masses((ROOT / "examples/drum/drum.toml").read_text())),
            no_files + (["--set", "run.t_end=0.05"] if not full else []),
        ),
        "materials": (MATERIALS, no_files),
        # (builds that know rotation; a scene A does not know is reported, not failed)
        "dense bed, rotating": (DENSE.replace("[domain]", "[integrator]\nrotation = true\n[domain]"), no_files),
        "drum, rotating": ((ROOT / "examples/drum/drum.toml").read_text(), no_files + (["--set", "run.t_end=0.05"] if not full else [])),
    }


#: Three materials poured into a box of the third's: each pair's law the mix of its materials
#: but one given in part by an [[interactions]] entry (with its own near-field), a velocity-
#: dependent restitution mixed with constant ones, walls of a material with a key of their own.
MATERIALS = """[run]
t_end = 0.15
record_every = 0.01
[domain]
upper = [0.1, 0.1, 0.2]
[domain.walls]
material = "steel"
friction_dynamic = 0.15
[forces]
gravity = [0, 0, -9.81]
[contact]
restitution = 0.5
[nearfield]
alpha1 = 1e-6
beta1 = 1.0
alpha2 = 1e-9
beta2 = 2.0
cutoff = 0.006
[[materials]]
name = "glass"
density = 2500
restitution = 0.9
friction_static = 0.3
friction_dynamic = 0.2
[[materials]]
name = "rubber"
density = 1100
restitution = 0.6
restitution_velocity = 3.0
restitution_min = 0.2
friction_static = 0.8
friction_dynamic = 0.6
[[materials]]
name = "steel"
density = 7800
restitution = 0.7
friction_static = 0.2
friction_dynamic = 0.2
[[interactions]]
pair = ["rubber", "glass"]
friction_static = 0.5
nearfield = false
[[particles]]
material = "glass"
count = 150
region = { lower = [0, 0, 0.05], upper = [0.1, 0.1, 0.2] }
radius = [0.003, 0.004]
velocity = [0, 0, -0.5]
velocity_spread = 0.1
[[particles]]
material = "rubber"
count = 150
region = { lower = [0, 0, 0.05], upper = [0.1, 0.1, 0.2] }
radius = [0.003, 0.004]
velocity_spread = 0.1
"""


def point_masses(text: str) -> str:
    """An example as it was before rotation (the scenes builds before it also run)."""
    text = text.replace("[integrator]\nrotation = true\n", "[integrator]\n").replace("rolling_friction = 0.05\n", "")
    return text.replace("dt_max = 1e-4\n", "")


def lined(text: str) -> str:
    """The drum with the rough lining its point masses need (the example before rotation)."""
    return text + "\n[domain.walls]\nfriction_static = 2.5\nfriction_dynamic = 2.0\n"


def run(pkg: Path, work: Path, text: str | None, extra: list[str], verb="run") -> tuple[Path, float]:
    d = Path(tempfile.mkdtemp(dir=work))
    args = [verb]
    if text is not None:
        (d / "s.toml").write_text(text)
        args.append(str(d / "s.toml"))
    env = dict(os.environ, PYTHONPATH=str(pkg))
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "partflow", *args, "--out", str(d / "out"), "-q", *extra], env=env, capture_output=True, text=True
    )
    if p.returncode != 0:
        raise RuntimeError(f"{pkg}: {args} {extra}: {p.stderr[-800:]}")
    return d / "out", time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--full", action="store_true")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp())
    rows = ["| scene | final.csv | series.csv | A s | B s |", "|---|---|---|---|---|"]
    ok = True
    try:
        for name, (text, extra) in scenes(args.full).items():
            try:
                oa, ta = run(args.a, work, text, extra)
            except RuntimeError as e:
                if "rotating" in name and "rotation" in str(e):
                    rows.append(f"| {name} | (A does not know rotation) | | | |")
                    continue
                raise
            ob, tb = run(args.b, work, text, extra)
            same = [(oa / f).read_bytes() == (ob / f).read_bytes() for f in ("final.csv", "series.csv")]
            ok &= all(same)
            rows.append(f"| {name} | {'same' if same[0] else 'DIFFERS'} | {'same' if same[1] else 'DIFFERS'} | {ta:.2f} | {tb:.2f} |")
        # A's checkpoint (at half time) resumed by B ends where B's straight run ends
        # (the half time is a recording time: a run lands a step on each, so a straight run
        # passes through the state the checkpoint holds)
        for name, full, t_end in (("dense bed", DENSE, 0.4), ("materials", MATERIALS.replace("t_end = 0.15", "t_end = 0.16"), 0.16)):
            text = full.replace(f"t_end = {t_end}", f"t_end = {t_end / 2}")
            oa, _ = run(args.a, work, text, ["--set", "output.formats=[]"])
            ob, _ = run(args.b, work, full, ["--set", "output.formats=[]"])
            env = dict(os.environ, PYTHONPATH=str(args.b))
            p = subprocess.run(
                [sys.executable, "-m", "partflow", "resume", str(oa), "--t-end", str(t_end), "-q"], env=env, capture_output=True, text=True
            )
            same = p.returncode == 0 and (oa / "final.csv").read_bytes() == (ob / "final.csv").read_bytes()
            ok &= same
            why = "same" if same else ("DIFFERS" if p.returncode == 0 else f"refused: {p.stderr.strip()[-200:]}")
            rows.append(f"| {name}, A's checkpoint at {t_end / 2:g} s resumed by B to {t_end:g} s | {why} | | | |")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    table = "\n".join(rows)
    print(table)
    if args.out:
        with open(args.out, "a") as fh:
            fh.write(f"\n### same_results.py, {time.strftime('%Y-%m-%d %H:%M')}: A = {args.a}, B = {args.b}\n\n{table}\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

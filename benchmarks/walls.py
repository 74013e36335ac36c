"""What walls cost: a 10⁵-sphere run in the plain box against the same run with 20 extra walls
and a 10,000-triangle mesh (issue 16: at most 1.5× the plain box's time).

    python benchmarks/walls.py [--n 100000] [--rounds 2] [--out benchmarks/RESULTS.md]

The spheres (radius 2 mm, volume fraction 0.2, Gaussian velocities 0.5 m/s, e = 0.9, no
gravity) fill the box (0.28 m for 10⁵) up to 1.2 mm from its faces, where the walls are; each
run takes 300 explicit steps of 2e-5 s (the same steps in every configuration), in which the
spheres within ~3 mm of a wall meet it. Configurations:

- ``box``: the domain's six faces only;
- ``walls``: the box plus 20 walls that the gas meets: 12 planes cutting the box's edges off
  (chamfers), 4 posts (cylinders, outside) and 4 cones (inside, wide), all within
  the box;
- ``walls+mesh``: those plus a closed mesh of 10,092 triangles, the box's own faces finely
  triangulated just inside them (the spheres meet the mesh, not the faces).

Measured: the loop's wall time (summary.json), alternating configurations round by round on
this machine; the ratios to ``box`` in the same round. Appends a section to ``--out``
(default: print it).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

R = 0.002
L = 0.2  # set by main() for the count: the spheres fill 0.2 of the region


def box_for(n: int) -> float:
    return round((n * 4 / 3 * np.pi * R**3 / 0.2) ** (1 / 3) + 0.024, 4)


def scenario(n: int, walls: str) -> str:
    return f"""[run]
t_end = 0.006
record_every = 0.006
seed = 1
[integrator]
scheme = "explicit"
adaptive = false
dt = 2e-5
[domain]
upper = [{L}, {L}, {L}]
[contact]
restitution = 0.9
[[particles]]
count = {n}
radius = {R}
density = 2500
region = {{ lower = [0.0012, 0.0012, 0.0012], upper = [{L - 0.0012:.4f}, {L - 0.0012:.4f}, {L - 0.0012:.4f}] }}
velocity_spread = 0.5
{walls}
[output]
formats = []
"""


def twenty_walls() -> str:
    out = []
    c = L / 2
    # 12 chamfers: a plane across each edge of the box, 10 mm in from it
    for a in range(3):
        b, d = [k for k in range(3) if k != a]
        for sb in (-1, 1):
            for sd in (-1, 1):
                normal = [0.0, 0.0, 0.0]
                normal[b], normal[d] = -sb, -sd
                point = [c, c, c]
                point[b] = c + sb * (c - 0.005)
                point[d] = c + sd * (c - 0.005)
                out.append(f'[[walls]]\ntype = "plane"\npoint = {point}\nnormal = {normal}')
    # 4 posts along z near the side centres, 3 mm thick; 4 wide cones at the top and bottom
    for x, y in ((0.03, c), (L - 0.03, c), (c, 0.03), (c, L - 0.03)):
        out.append(
            f'[[walls]]\ntype = "cylinder"\npoint = [{x}, {y}, {c}]\naxis = [0, 0, 1]\nradius = 0.003\nextent = [{-(c - 0.01)}, {c - 0.01}]\ninside = false'
        )
    for z, ax in ((0.002, 1), (L - 0.002, -1)):
        for r0 in (0.3, 0.32):
            rr = f"[{r0 * L / 2:.4f}, {r0 * L / 2 + 0.001:.4f}]"
            out.append(f'[[walls]]\ntype = "cone"\npoint = [{c}, {c}, {z}]\naxis = [0, 0, {ax}]\nradii = {rr}\nextent = [0, 0.001]')
    return "\n".join(out)


def mesh_file(path: Path, per_side: int = 29) -> int:
    """The box [e, L − e]³ (e = 0.001) as 6 × 2 × per_side² triangles, binary STL."""
    from stl import mesh as stl_mesh

    e = 0.001
    g = np.linspace(e, L - e, per_side + 1)
    tris = []
    for a in range(3):
        b, d = [k for k in range(3) if k != a]
        for side in (e, L - e):
            for i in range(per_side):
                for j in range(per_side):
                    q = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = [0.0, 0.0, 0.0]
                        p[a], p[b], p[d] = side, g[i + di], g[j + dj]
                        q.append(p)
                    tris += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    m = stl_mesh.Mesh(np.zeros(len(tris), dtype=stl_mesh.Mesh.dtype))
    m.vectors[:] = np.array(tris)
    m.save(str(path))
    return len(tris)


def run(scene: Path, out: Path) -> dict:
    subprocess.run([sys.executable, "-m", "partflow", "run", str(scene), "--out", str(out), "-q"], check=True)
    return json.loads((out / "summary.json").read_text())


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=100_000)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--out")
    a = p.parse_args()
    global L
    L = box_for(a.n)
    tmp = Path(tempfile.mkdtemp(prefix="partflow-walls-"))
    ntri = mesh_file(tmp / "box.stl")
    walls = twenty_walls()
    configs = {
        "box": scenario(a.n, ""),
        "walls": scenario(a.n, walls),
        "walls+mesh": scenario(a.n, walls + f'\n[[walls]]\ntype = "mesh"\nfile = "{tmp / "box.stl"}"'),
    }
    scenes = {}
    for k, text in configs.items():
        scenes[k] = tmp / f"{k}.toml"
        scenes[k].write_text(text)
    times = {k: [] for k in configs}
    info = {}
    for r in range(a.rounds):
        for k in configs:
            s = run(scenes[k], tmp / f"out-{k}")
            times[k].append(s["wall_time_s"])
            info[k] = s
            print(
                f"round {r} {k}: loop {s['wall_time_s']:.2f} s, {s['steps']} steps, {s['particle_steps_per_s']:.3g} particle-steps/s",
                flush=True,
            )
    lines = [
        "",
        f"## Walls (benchmarks/walls.py, {a.n:,} spheres in a {L} m box, 300 explicit steps, {a.rounds} rounds)",
        "",
        "| configuration | loop (s), median | × box (same rounds) | particle-steps/s |",
        "|---|---|---|---|",
    ]
    for k in configs:
        ratios = [t / b for t, b in zip(times[k], times["box"])]
        lines.append(
            f"| {k} | {statistics.median(times[k]):.2f} | {statistics.median(ratios):.2f} | {info[k]['particle_steps_per_s']:.3g} |"
        )
    lines.append("")
    lines.append(f"walls: 12 chamfer planes, 4 posts, 4 cones; mesh: {ntri:,} triangles (the box's faces, 29 × 29 squares each).")
    text = "\n".join(lines) + "\n"
    if a.out:
        with open(a.out, "a") as fh:
            fh.write(text)
    print(text)


if __name__ == "__main__":
    main()

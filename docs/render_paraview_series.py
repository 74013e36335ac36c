"""Renders the last frame of a run's ParaView series (particles.pvd + box.vtr) headless.

    python docs/render_paraview_series.py RUN_DIR docs/paraview-series.png

Reads the files exactly as ParaView does (VTK's XML readers, through pyvista) and draws the
spheres at their radius, coloured by speed, inside the box outline.
"""

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pyvista as pv

run_dir, png = Path(sys.argv[1]), sys.argv[2]
frames = [d.get("file") for d in ET.parse(run_dir / "particles.pvd").getroot().iter("DataSet")]
cloud = pv.read(run_dir / frames[-1])
box = pv.read(run_dir / "box.vtr")
glyphs = cloud.glyph(geom=pv.Sphere(radius=1.0, theta_resolution=16, phi_resolution=16), scale="radius", orient=False)
pv.OFF_SCREEN = True
p = pv.Plotter(off_screen=True, window_size=(900, 900))
p.add_mesh(glyphs, scalars="speed", cmap="viridis", scalar_bar_args={"title": "speed [m/s]"})
p.add_mesh(box.outline(), color="black", line_width=2)
p.camera_position = "iso"
p.reset_camera()
p.camera.elevation = -10
p.camera.zoom(0.95)
p.screenshot(png)
print("wrote", png)

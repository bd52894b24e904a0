"""Build grains from outline files and compare their exact mass properties.

    python examples/shape_from_outline.py [OUT_DIR]
"""

import sys
from pathlib import Path

import spheropoly as sp
from spheropoly.viz.shape_preview import save_shape_preview

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)
for name in ["cow", "star", "L", "pill"]:
    shape = sp.shapes.load(name)  # area-equivalent diameter 1
    fid = shape.fidelity
    extra = f", Hausdorff {fid.hausdorff:.3f}" if fid else ""
    print(f"{name:5s}: {shape.n_vertices:3d} vertices, r = {shape.radius:.3f}, "
          f"A = {shape.area:.5f}, J = {shape.second_moment:.5f}{extra}")
    save_shape_preview(shape, out / f"{name}.png")

# the same cow with a bigger sweep radius and a vertex budget: rounder, fewer vertices
blunt = sp.shapes.load("cow", radius=0.05, max_vertices=25)
print(f"blunt cow: {blunt.n_vertices} vertices, "
      f"area error {100 * blunt.fidelity.area_error:+.2f} %")

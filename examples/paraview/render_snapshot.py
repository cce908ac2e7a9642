"""Renders one particle snapshot of a run with ParaView: the pellets' spheres coloured by their
pellet's compressive force, the walls (can, chute, belts) as moved at that time, see-through
with their edges drawn, optionally the contact network as lines; seen along the can's
rotation axis (y). Reads the folder that `pelletdem export RUN --vtk DIR` writes.

  pelletdem export can.h5 --vtk can-vtp
  xvfb-run -a pvbatch examples/paraview/render_snapshot.py can-vtp can.png [--snapshot K]
        [--size W H] [--contacts] [--no-legend]

Debian's ParaView renders through X only (its build has neither EGL nor OSMesa), hence the
virtual X server of xvfb-run on a machine without a display. Run by pvbatch or pvpython, not
python3.
"""
import argparse
import os

import numpy
from paraview import servermanager, simple
from vtkmodules.util import numpy_support


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", help="the folder of `pelletdem export --vtk`")
    ap.add_argument("out", help="the picture (.png)")
    ap.add_argument("--snapshot", type=int, default=-1, help="snapshot index (default: the last)")
    ap.add_argument("--size", type=int, nargs=2, default=[1200, 900], metavar=("W", "H"))
    ap.add_argument("--contacts", action="store_true", help="draw the contact network (lines by normal force)")
    ap.add_argument("--no-legend", action="store_true", help="no colour bar and no time label")
    ap.add_argument("--max-force", type=float, help="N, the colour scale's top (default: the snapshot's 95th "
                    "percentile of the spheres' compressive force: a few wedged pellets carry several times the rest)")
    args = ap.parse_args()

    particles = simple.PVDReader(FileName=os.path.join(args.folder, "particles.pvd"))
    walls = simple.PVDReader(FileName=os.path.join(args.folder, "walls.pvd"))
    times = list(particles.TimestepValues)
    time = times[args.snapshot]

    view = simple.CreateView("RenderView")
    view.ViewSize = args.size
    view.ViewTime = time
    view.Background = [1, 1, 1]
    view.OrientationAxesVisibility = 0
    # (ParaView 5.11 draws the background from its palette unless told to use this one)
    if hasattr(view, "UseColorPaletteForBackground"):
        view.UseColorPaletteForBackground = 0

    # each sphere at its radius (the glyph source's radius is 0.5: scale by the diameter)
    spheres = simple.Glyph(Input=particles, GlyphType="Sphere")
    spheres.ScaleArray = ["POINTS", "radius"]
    spheres.ScaleFactor = 2.0
    spheres.GlyphMode = "All Points"
    spheres.OrientationArray = ["POINTS", "No orientation array"]
    spheres.GlyphType.ThetaResolution = 16
    spheres.GlyphType.PhiResolution = 12
    shown = simple.Show(spheres, view)
    simple.ColorBy(shown, ("POINTS", "compressive_force"))
    lut = simple.GetColorTransferFunction("compressive_force")
    lut.ApplyPreset("Viridis (matplotlib)", True)
    top = args.max_force
    if top is None:
        particles.UpdatePipeline(time)
        force = numpy_support.vtk_to_numpy(servermanager.Fetch(particles).GetPointData().GetArray("compressive_force"))
        top = float(numpy.percentile(force, 95)) if len(force) else 1.0
    lut.RescaleTransferFunction(0.0, max(top, 1e-9))
    simple.GetOpacityTransferFunction("compressive_force").RescaleTransferFunction(0.0, max(top, 1e-9))
    if not args.no_legend:
        shown.SetScalarBarVisibility(view, True)
        bar = simple.GetScalarBar(lut, view)
        bar.Title = "compressive force (N)"
        bar.ComponentTitle = ""
        bar.TitleColor = bar.LabelColor = [0, 0, 0]
        bar.WindowLocation = "Lower Right Corner"
        bar.RangeLabelFormat = "%.2f"
        bar.AddRangeLabels = 1

    surface = simple.Show(walls, view)
    simple.ColorBy(surface, None)
    surface.DiffuseColor = surface.AmbientColor = [0.55, 0.6, 0.7]
    surface.Opacity = 0.12
    edges = simple.Show(simple.FeatureEdges(Input=walls), view)
    simple.ColorBy(edges, None)
    edges.DiffuseColor = edges.AmbientColor = [0.2, 0.2, 0.25]

    if args.contacts:
        contacts = simple.PVDReader(FileName=os.path.join(args.folder, "contacts.pvd"))
        lines = simple.Show(contacts, view)
        simple.ColorBy(lines, ("CELLS", "normal_force"))
        lines.LineWidth = 2.0
        simple.GetColorTransferFunction("normal_force").ApplyPreset("Inferno (matplotlib)", True)
        lines.RescaleTransferFunctionToDataRange(False, True)

    if not args.no_legend:
        label = simple.Text(Text="t = %.3f s (snapshot %d of %d)" % (time, times.index(time), len(times)))
        shown_label = simple.Show(label, view)
        shown_label.Color = [0, 0, 0]
        shown_label.FontSize = 14
        shown_label.WindowLocation = "Upper Left Corner"

    # along the rotation axis: from -y, z up, the whole can in the frame
    view.ResetCamera()
    camera = view.GetActiveCamera()
    focal = camera.GetFocalPoint()
    distance = camera.GetDistance()
    camera.SetPosition(focal[0], focal[1] - distance, focal[2])
    camera.SetViewUp(0, 0, 1)
    view.CameraParallelProjection = 1  # (the can's front and back edges coincide)
    view.ResetCamera()
    simple.Render(view)
    simple.SaveScreenshot(args.out, view, ImageResolution=args.size)
    print("%s: snapshot %d at t = %.4g s" % (args.out, times.index(time), time))


if __name__ == "__main__":
    main()

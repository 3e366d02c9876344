"""softquad.viz: result output.

- `softquad.viz.vtk_export`: VTU / PVD time series for ParaView (meshio); no matplotlib.
- `softquad.viz.plots`: matplotlib (Agg) plots of the paper's Figs. 4-7 and arm renderings.

Import the submodules directly (kept lazy so `import softquad.viz` stays cheap).
"""

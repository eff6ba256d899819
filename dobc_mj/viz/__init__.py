"""What people look at: Rerun replays and the jobs' figures (``matplotlib.figure.Figure``, no backend switch)."""

#: Displacement scale of the replays' 3D view: slabs are drawn at 20 × their absolute displacement
#: (0.15 m → 3 m). Here, not in :mod:`dobc_mj.viz.replay`, so the command line shows it without importing Rerun.
EXAGGERATION = 20.0

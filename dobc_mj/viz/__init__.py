"""What people look at: Rerun replays and the jobs' figures (``matplotlib.figure.Figure``, no backend switch)."""

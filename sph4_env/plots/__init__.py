"""Figures of the arm's analysis (matplotlib, imported only here): the workspace with its singular sets
(:mod:`~sph4_env.plots.workspace`, ``scripts/plot_workspace.py``) and the reach-envelope paper's envelope
(:mod:`~sph4_env.plots.envelope`, ``scripts/plot_envelope.py``)."""

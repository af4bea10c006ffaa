"""The paper's vision experiments (Zenker et al. 2013, Figs. 4, 6-9) and accuracy under motion blur.

Kept apart from the classifier the robot runs: :mod:`~amos.experiments.measure`
measures, :mod:`~amos.experiments.results` writes and reads the result files,
:mod:`~amos.experiments.plots` draws the figures and report from those files,
and :mod:`~amos.experiments.cli` is ``amos vision experiments``.
"""

"""The command lines, installed as console scripts with the package (``pip install "sph4-env[train]"``).

Each module holds one command's argument parser and ``main(argv) -> int``, its exit status (``--help`` and a
user's mistake leave through ``SystemExit``: a mistake with status 2 and one line on stderr). Where the command
makes something, ``run(argv)`` does what ``main`` does and returns it (the run, the report's JSON object, ...).
From a checkout, ``python scripts/<module>.py`` and ``python -m agents.commands.<module>`` run the same ``main``.

- ``sph4-train`` (:mod:`agents.commands.train`): train a recipe into a run folder
- ``sph4-evaluate`` (:mod:`agents.commands.evaluate`): the evaluation report of models and baselines
- ``sph4-sweep`` (:mod:`agents.commands.sweep`): configurations x seeds on Ray Tune, with their statistics
- ``sph4-compare-algorithms`` (:mod:`agents.commands.compare_algorithms`): several sweeps' configurations compared
- ``sph4-train-adaptation`` (:mod:`agents.commands.train_adaptation`): ``paper_ik_learned``'s sag estimator
- ``sph4-render-episode`` (:mod:`agents.commands.render_episode`): one episode as an MP4 or PNG frames
- ``sph4-plot-learning-curves`` (:mod:`agents.commands.plot_learning_curves`): runs' validation curves
- ``sph4-plot-time-to-quality`` (:mod:`agents.commands.plot_time_to_quality`): the suite's quality over wall time
- ``sph4-plot-workspace`` (:mod:`agents.commands.plot_workspace`): the arm's workspace and singular surfaces
- ``sph4-plot-envelope`` (:mod:`agents.commands.plot_envelope`): the reach-envelope paper's envelope
- ``sph4-singular-report`` (:mod:`agents.commands.singular_report`): the singular analysis on the papers' models
- ``sph4-generate-catalogue`` (:mod:`agents.commands.generate_catalogue`): regenerate the shipped symbolic data
- ``sph4-dataset`` (:mod:`agents.commands.dataset`): a Minari dataset of a classical tracker's episodes

Nothing is imported here: each command loads only what it needs.
"""

from agents.support.identity import require_own_package

require_own_package()  # refuse to load under another distribution's 'agents' (agents.support.identity)

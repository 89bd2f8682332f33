"""The trackers the project compares and imitates, behind one batched interface (:class:`Tracker`).

``geometric``
    The paper's plan of each task (:class:`~agents.trackers.plan.PlanTracker`): followed point after point on the
    analytic backend, where the joints land on every point; under dynamics the plan point beyond the tip's
    progress is targeted instead (servos never stand exactly on a point).
``clik``
    Closed-loop inverse kinematics, damped least squares (:class:`~agents.trackers.clik.ClikTracker`; the laws
    and their options in :mod:`agents.trackers.clik`). Default reference ``"clock"`` (a trapezoidal profile at
    100 mm/s); ``reference="projection"`` is the time-invariant law imitation learns from.
``paper_ik``
    The paper's closed-form IK closed loop (:class:`~agents.trackers.paper_ik.PaperIKTracker`): every step to the
    farthest point of the segment one step can reach, exactly on the line where a step can be exact.
``paper_ik_servo``
    The same closed loop steered by where the joints will *settle* (``settled_joints``): a model-based classical
    tracker under MuJoCo (it knows its own commands, the servo gains and the link masses of the design);
    ``paper_ik`` on the analytic backend.
``paper_ik_adaptive``
    ``paper_ik_servo`` with the sag estimated online from the servo error it measures (recursive least squares
    over the exact sag basis: :mod:`agents.trackers.adaptive`): an adaptive classical tracker.
``paper_ik_learned``
    ``paper_ik_servo`` with the sag inferred by a learned adaptation module from the last steps' servo errors and
    commands (:mod:`agents.trackers.learned`, trained by :mod:`agents.training.adaptation` on plants drawn from a
    distribution): a learned tracker with memory.
``paper_ik_oracle``
    ``paper_ik_servo`` on the true plant's settled joints (``plant_settled_joints``): what a tracker that knew the
    arm would do, the per-plant limit of model-based tracking.
``paper_ik_mpc``
    The reference that knows everything (:mod:`agents.trackers.mpc`): the exact motion, computed at reset, tracked
    by model-predictive control on a copy of the true plant's simulator state (its sag, its servos' lag, its
    friction and force limits, the joints without encoder delay or noise). Slow, and it reads what no controller
    can: the bound of any tracker's deviation on a plant; ``paper_ik`` on the analytic backend.
``paper_ik_safe``
    ``paper_ik`` with its redundant joint (q2, and the branch where a crossing allows it) planned at reset to keep
    the singular sets as far as possible within the speed box (:mod:`agents.trackers.safe`: a bottleneck dynamic
    programme over the segment's points and q2), followed exactly where a step can be.
``paper_ik_optimal``
    The exact motion with the best env return under its reward weights, planned at reset and played back step by
    step (:mod:`agents.trackers.optimal`: a dynamic programme whose layers are control steps over the segment's
    points × q2 × branch, the env's reward of each step, within ``paper_ik_safe``'s budget factor of its grid's
    fewest steps; ``paper_ik``'s and ``paper_ik_safe``'s own motions are candidates beside the grid's optimum).

Every one implements :class:`~agents.trackers.base.Tracker` (N arms acting on joints: a native vector env's
sub-envs, or one env); :func:`make_tracker` builds any of them by name for an env's parameters and N arms, and
:class:`~agents.trackers.adapter.EnvTracker` drives one ``gymnasium`` env with one of them.
"""

from __future__ import annotations

from agents.support.identity import require_own_package

require_own_package()  # refuse to load under another distribution's 'agents' (agents.support.identity)

from .adapter import EnvTracker
from .adaptive import AdaptiveTracker
from .base import STEERS_BY, Tracker
from .clik import ClikTracker
from .factory import TRACKERS, make_tracker
from .learned import LearnedAdaptiveTracker
from .mpc import MPCTracker
from .optimal import OptimalTracker
from .paper_ik import PaperIKTracker
from .plan import PlanTracker
from .safe import SafeTracker

__all__ = ["STEERS_BY", "TRACKERS", "AdaptiveTracker", "ClikTracker", "EnvTracker", "LearnedAdaptiveTracker",
           "MPCTracker", "OptimalTracker", "PaperIKTracker", "PlanTracker", "SafeTracker", "Tracker", "make_tracker"]

r"""The paper in one place: its arms' scenarios, its operators and its figures.

"Constraints Compliant Control: constraints compatibility and the displaced
configuration approach". The control law itself (compatible bounds, the
displaced configuration, the scaling) is robot-agnostic and lives in
:mod:`rcc_gym.control`; the arms are :mod:`rcc_gym.robots.specs` with their
MJCF models. This subpackage holds what is specific to the paper's
simulations:

==========================  ===============================================================
paper                       module
==========================  ===============================================================
IV-A, 3R planar arm         :mod:`rcc_gym.paper.scenarios` (:func:`~rcc_gym.paper.scenarios.run_paper_3r`:
                            the run at the level of the law, with its second task on ``q₃``;
                            :func:`~rcc_gym.paper.scenarios.paper_3r_targets`), Fig. 8:
                            :func:`rcc_gym.paper.figures.make_fig8`
IV-B, 7R arm and a wall     :mod:`rcc_gym.paper.scenarios` (start, waypoints,
                            :func:`~rcc_gym.paper.scenarios.paper_7r_targets`) in the env
                            ``RCC-7R-Wall-v0``, Fig. 10 and the measured events:
                            :func:`rcc_gym.paper.figures.make_fig10`,
                            :func:`~rcc_gym.paper.figures.wall_events`
both, in the envs           :class:`rcc_gym.paper.operators.PaperOperator` (``--agent paper``)
Appendix A, Fig. 11         :mod:`rcc_gym.paper.fig11`: braking into a position limit under the
                            compatible bound (33) and under the bound of ref. [6]
==========================  ===============================================================

``rcc-gym figures --out DIR`` writes Fig. 8, 10 and 11; ``rcc-gym core-3r``
prints the violation counts of IV-A.
"""

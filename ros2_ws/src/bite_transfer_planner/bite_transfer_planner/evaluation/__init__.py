"""Simulation evaluation: the paper's Table III and the trade-off sweep of Fig. 3 (left)
(Appendix D "Simulation Experiments").

    bite-transfer evaluate --trials 500 --out DIR            # Table III -> DIR/table.md, results.json
    bite-transfer evaluate --trials 0 --sweep --out DIR      # Fig. 3 left -> DIR/sweep.json, sweep.png
    bite-transfer evaluate ... --fixed-vs-ce                 # + DIR/fixed_vs_ce.json

=================  ================================================================
module             what
=================  ================================================================
trials.py          the random trials, their scenes, the regimes
runner.py          one (trial, regime) plan as a record; the process pool
stats.py           normalisation, per-regime summaries, Table III's ordering checks
table.py           Table III (results.json, table.md)
sweep.py           the weight sweep and its plot (sweep.json, sweep.png)
fixed_vs_ce.py     the fixed-pose baseline against ce (fixed_vs_ce.json)
=================  ================================================================

The command line (options, outputs, exit codes) is cli/evaluate.py.

Trials (:func:`~.trials.make_trials`, a seeded numpy Generator, reproducible from ``--seed``):
the food type uniform over ``FOOD_TYPES``; per-axis scale uniform in ``SCALE_RANGE`` (default
sizes of bite_transfer_core's geometry/foods.py times the scale); the pose on the fork is a
preset from ``PRESETS`` (uniform) composed with an extra rotation about the tine tips (the
fork_tip origin): yaw about the tines uniform in +-``MAX_EXTRA_DEG`` and tilts about fork x
and y uniform in +-``MAX_EXTRA_DEG``/2; then the food is moved along the tines so that the
tips are inside it, 3 mm short of its far side (:func:`~.trials.skewer`; the presets alone can
leave the tips outside a non-uniformly scaled food).  Every trial has its own planner seed;
all regimes of a trial share it (so they share the goal set).

Regimes (:data:`~.trials.REGIMES`; weights (beta_E, beta_C, gamma_C), Eqs. 11-15):

==================  ==========  =================  =========================================
name                method      weights            Table III column
==================  ==========  =================  =========================================
ce                  ce          (1, 10, 10)        beta_C-, gamma_C-, beta_E- (Table II)
high-comfort        ce          (0.1, 50, 50)      beta_C up, gamma_C up, beta_E down
high-efficiency     ce          (10, 1, 1)         beta_C down, gamma_C down, beta_E up
distance            distance    (none)             Dist-Only
fixed (optional)    fixed       (none)             not in Table III (the user study's baseline)
==================  ==========  =================  =========================================

Reported costs per successful plan: comfort_path = mean J_C (Eq. 13) over the plan's
waypoints (the trajectory's comfort, evaluated with a ComfortCache of the trial's scene),
comfort_goal = J_C at the goal, efficiency = J_E (Eq. 9) at the goal.

Normalisation (:data:`~.stats.NORMALISATION`): per trial, each metric of each regime is
divided by the largest value of that metric over the regimes evaluated in the same run for
that trial, so every normalised value lies in [0, 1] (1 = the worst regime on that trial) and
trials with different foods weigh the same.  Only trials on which every regime succeeded enter
the normalised statistics; raw means are over each regime's own successful plans.  Note that
the normalised numbers therefore depend on which regimes were run together (``--regimes``).
The sweep normalises the same way over all its weight settings (grid, Table II, distance).

Parallelism (engines.py): a spawn-context multiprocessing pool (``--engine local``, the default)
or Ray tasks (``--engine ray``); each worker process builds one BitePlanner (one pybullet
client) and reuses it for all its plans; one job is one (trial, regime) plan, and the results do
not depend on the engine.  A plan whose Ray worker died on every attempt is kept as a record of
status WORKER_LOST.  Progress is a tqdm bar on stderr.  Ctrl-C stops the engine, writes what
finished (marked ``"interrupted": true``) and exits with 130.
"""

"""The experiments behind the committed results, not the product.

Each module is a script run from the repository root as ``python -m research.<name> ...``: the PPO runner of the
RL grids (:mod:`research.ppo`), the grid driver (:mod:`research.rl_grid`), the figure and table maker
(:mod:`research.plot_rl`) and the probes that explain a result (:mod:`research.phi_probe`,
:mod:`research.pair_kinds`, :mod:`research.tau_ceiling`, :mod:`research.action_repeat_probe`,
:mod:`research.pick_cube_views`). Their outputs live in ``research/results/``, each folder with a README that
regenerates its tables and figures. The modules import each other as modules (``from research.ppo import train``),
never by file path. What a user runs (PPO on a shaped env, your own env, scoring a video) is in ``examples/``.
"""

"""What can be collected and shaped: the task catalogue, :class:`~.spec.TaskSpec` (a user's own env as data), env
factories for Meta-World, pick-cube and robosuite."""

from rewarding_dino_gym._deprecated import forward_names

# the 0.1 module tasks.py's names, for one release
__getattr__ = forward_names(__name__)

"""What can be collected and shaped: the task catalogue, :class:`~.spec.TaskSpec` (a user's own env as data), env
factories for Meta-World, pick-cube and robosuite."""

"""``rdino``: one subcommand per stage, each generated from the stage's config dataclass (:mod:`.config`)."""

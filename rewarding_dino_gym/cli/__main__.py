"""``python -m rewarding_dino_gym.cli``: the ``rdino`` command."""

import sys

from rewarding_dino_gym.cli.main import main

sys.exit(main())

"""``python -m spherical_gym.training ARGS`` is ``spherical-gym train ARGS``."""

import sys

from spherical_gym.training.train import main

sys.exit(main())

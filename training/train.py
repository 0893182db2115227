"""``python -m training.train ARGS`` is ``spherical-gym train ARGS`` (see :mod:`spherical_gym.training`).

python -m training.train sac --out runs/sac               # a shipped recipe, by name
python -m training.train my_recipe.toml --resume --timesteps 250000
"""

import sys

from spherical_gym.training.train import main

if __name__ == "__main__":
    sys.exit(main())

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import ship_gym  # noqa: E402,F401  (registers the ids)

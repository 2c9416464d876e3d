"""Random search over controller gains: `sitl tune` (sitl/tuning.py), kept here for the
benchmark habit.

    python bench/tune.py flct --rules prose --samples 60 --seed 7 [--write]
    python bench/tune.py pid --samples 200 --seed 8

History of the shipped defaults: FLCT's gains came from `flct --samples 110 --seed 7` (the
best 'prose' configuration), run on the code of commit "Drivable reference: sideslip at
the heading reference's own rate", with the controllers then reading the plant's lateral
speed (now estimator='oracle'); the PID's from `pid --samples 200 --seed 8` (score 6.73),
re-run on the code of commit "Turning pressure floor". Each rule base's own best gains on
the current code are in sitl/tuned_gains.toml, and the report compares the three at them.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.tuning import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())

"""Verification a referee would ask for: does the code solve its own equations?

    python tools/verify.py [--out renders/verification] [--runs runs/verification] [--quick]
                           [--only energy split wave film jet orders sensitivity]
                           [--reuse same-code|any|never] [--energy-dx DX ...] [--wave-dx DX ...]

* ``energy``: the energy budget (``/energy`` of every run) of lobovsky_03 to T = 8 at each
  ``--energy-dx`` (default 20, 10, 6 and the shipped 3 mm; the validation's runs in
  runs/validation are reused), its drift against the aim of 1 % of the initial potential
  energy, and the particles clinging to the walls (with the validation's lobovsky_06);
* ``split``: where the drift is: the pressure terms' energy residual by pair kind (fluid-fluid,
  fluid-wall) on the coarse dam break, in float64;
* ``wave``: ``configs/standing_wave.toml`` at each ``--wave-dx`` (20, 10, 5 mm): period against
  omega^2 = g k tanh(k d), decay against nu = alpha h c0 / 8;
* ``film``: films 1-3 dx thick and droplets released against a dry wall: their fall against
  g t^2 / 2, as shipped and with eq. (7) as written;
* ``jet``: ``configs/jet_on_wall.toml``, a layer 1, 2, 4 and 10 dx thick running into a wall,
  with and without the wall support fix: the force against rho U^2 b + rho g b^2 / 2, the corner
  pressure against rho U^2 / 2 + rho g b;
* ``orders``: observed orders of convergence over dx at h = dx (the hydrostatic tank at 20, 10,
  5 mm; the wave's period; lobovsky_03's front and phase-one force) and over h / dx = 1, 1.3,
  1.6 at dx = 10 mm;
* ``sensitivity``: lobovsky_03 at 6 mm with c0 x 2 and x 3, alpha 0.02 and 0.1, the Shepard
  interval 10 and 50: the peaks against the experiment, the front, the force, the drift.

Writes ``REPORT.md`` and its figures into ``--out``. Runs are made or reused through
``taichi_sph.runs`` (the same scene and the same solver code). ``--quick``: coarse, short versions
of everything (for the tests), reported into ``<runs>/report``.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from taichi_sph.workflows.verification.command import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())

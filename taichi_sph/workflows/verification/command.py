"""``python tools/verify.py``: run (or reuse) the verification's runs (:mod:`.plan`), measure them
(:mod:`.metrics`) and write ``REPORT.md`` with its figures (:mod:`.report`) into ``--out``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ...report import REPO
from ...runs import Reuse
from . import plan
from .metrics import dam_break_metrics, energy_metrics, hydro_metrics, jet_metrics, sensitivity_metrics, wave_metrics
from .report import write_report

DESCRIPTION = ("Verification against exact or well-known answers: energy budget, standing wave, film on a wall, "
               "jet on a wall.")
ITEMS = ("energy", "split", "wave", "film", "jet", "orders", "sensitivity")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=DESCRIPTION)
    p.add_argument("--out", type=Path, default=None, help="report folder (default renders/verification; "
                                                           "with --quick: <runs>/report)")
    p.add_argument("--runs", type=Path, default=REPO / "runs" / "verification")
    p.add_argument("--quick", action="store_true", help="coarse, short versions of every item (tests)")
    p.add_argument("--only", nargs="*", default=list(ITEMS), choices=ITEMS)
    p.add_argument("--reuse", default="same-code", choices=["same-code", "any", "never"])
    p.add_argument("--energy-dx", type=float, nargs="*", default=list(plan.ENERGY_DX),
                   help="lobovsky_03's spacings to T = 8 (m; default %(default)s: the shipped 3 mm takes ~15 min)")
    p.add_argument("--wave-dx", type=float, nargs="*", default=list(plan.WAVE_DX),
                   help="the standing wave's spacings (m; default %(default)s)")
    a = p.parse_args(argv)
    reuse = Reuse.parse(a.reuse)
    log = lambda s: print(s, flush=True)  # noqa: E731
    a.runs.mkdir(parents=True, exist_ok=True)
    energy, waves, films, jets, split = [], [], [], [], None
    measured: dict[str, dict] = {}
    l03_runs: list = []

    def energy_of(path) -> dict:
        """A run's budget and clinging count, measured once (the clinging count reads its frames)."""
        key = str(Path(path).resolve())
        if key not in measured:
            measured[key] = energy_metrics(path)
        return measured[key]

    def lobovsky_runs() -> list:
        """lobovsky_03 at each --energy-dx, made or found once for the items that read them."""
        if not l03_runs:
            l03_runs.extend(plan.energy_runs(a.runs, a.quick, reuse, log, tuple(a.energy_dx)))
        return l03_runs

    if "energy" in a.only:
        energy = [energy_of(r.path) for r in lobovsky_runs()]
    if "split" in a.only:
        log("[verify] the pressure terms' residual by pair kind (lobovsky_03, float64, brute force)")
        split = plan.pressure_work_split(0.02, 0.1 if a.quick else 0.4)
    if "wave" in a.only:
        waves = [wave_metrics(r.path) for r in plan.wave_runs(a.runs, a.quick, reuse, log, tuple(a.wave_dx))]
    if "film" in a.only:
        log("[verify] the film on a dry wall, as shipped and with eq. (7) as written")
        films = [plan.run_film(label="as shipped (wall support fix)"),
                 plan.run_film(overrides=["numerics.wall_support_min=0"], label="eq. (7) as written")]
    if "jet" in a.only:
        jets = [jet_metrics(r.path) for r in plan.jet_runs(a.runs, a.quick, reuse, log)]
    orders, sens, l06 = {}, [], []
    if "orders" in a.only:
        hyd, hyd_h = plan.hydro_runs(a.runs, a.quick, reuse, log)
        hyd = [hydro_metrics(r.path) for r in hyd]
        l03 = [dam_break_metrics(r.path, energy_of(r.path)) for r in lobovsky_runs()]
        at = lambda ms: [m for m in ms if abs(m["dx"] - plan.ORDER_H_DX) < 1e-9]  # noqa: E731  (h = dx at that dx)
        orders = {"hydro": hyd, "hydro_h": at(hyd) + [hydro_metrics(r.path) for r in hyd_h], "waves": waves,
                  "l03": l03, "l03_h": at(l03) + [dam_break_metrics(r.path, energy_of(r.path))
                                           for r in plan.h_runs(a.runs, a.quick, reuse, log)]}
    if "sensitivity" in a.only:
        sens = sensitivity_metrics(plan.sensitivity_runs(a.runs, a.quick, reuse, log), energy_of)
    if "energy" in a.only and (REPO / "runs" / "validation" / "lobovsky_06" / "run.h5").is_file():
        l06 = [energy_of(REPO / "runs" / "validation" / "lobovsky_06" / "run.h5")]
    out = a.out or (a.runs / "report" if a.quick else REPO / "renders" / "verification")
    path = write_report(out, energy, split, waves, films, a.quick, jets, orders, sens, l06)
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

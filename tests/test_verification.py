"""``python tools/verify.py --quick``: every item's coarse version, one report with its figures."""
import re

from taichi_sph.workflows.verification.command import main
from taichi_sph.workflows.verification.metrics import fit_order, observed_order


def test_observed_order():
    assert observed_order([0.02, 0.01], [0.04, 0.01]) == [2.0]
    o = observed_order([0.02, 0.01, 0.005], [0.01, -0.005, 0.002])
    assert o[0] != o[0] and o[1] != o[1]                     # a sign change: no order (NaN)


def test_fit_order_finds_the_order_and_the_limit():
    import numpy as np
    h = np.array([0.02, 0.01, 0.006, 0.003])
    free = fit_order(h, 0.43 + 3.0 * h ** 1.5)                 # no exact answer: q0 fitted too
    assert abs(free["p"] - 1.5) < 0.011 and abs(free["f0"] - 0.43) < 1e-3 and free["converges"]
    err = fit_order(h, -2.0 * h ** 2, exact=0.0)               # an error: q0 = 0, log-log
    assert abs(err["p"] - 2.0) < 1e-9 and err["C"] < 0 and err["converges"]
    assert not fit_order(h, [0.005, 0.004, 0.006, 0.007], exact=0.0)["converges"]   # grows as dx falls
    assert fit_order(h, [0.01, -0.005, 0.002, 0.001], exact=0.0)["p"] != fit_order(h, h, 0.0)["p"]  # NaN
    assert not fit_order(h[:2], [1.0, 2.0])["converges"]      # too few values for a free q0


def test_the_quick_report_has_every_item_and_its_figures(ti_cpu, tmp_path, capsys):
    assert main(["--quick", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "report")]) == 0
    out = tmp_path / "report"
    text = (out / "REPORT.md").read_text()
    for png in ("energy.png", "energy_drift.png", "standing_wave.png", "film.png", "jet.png"):
        assert (out / png).stat().st_size > 5_000 and f"({png})" in text
    for heading in ("## 1. The energy budget", "## 2. A standing wave", "## 3. A film on a dry wall",
                    "## 4. A planar jet on a wall", "## 5. Observed orders of convergence", "## 6. Sensitivities"):
        assert heading in text
    row = next(line for line in text.splitlines() if line.startswith("| 20 | 450 |"))
    drift = float(re.findall(r"([-+]\d+\.\d+) %", row)[0])
    assert abs(drift) < 1.0                                   # % of the initial potential energy
    assert "over the fluid-wall pairs" in text
    wave = next(line for line in text.splitlines() if line.startswith("| 20 | 300 |"))
    assert abs(float(re.findall(r"([-+]\d+\.\d+) %", wave)[0])) < 3.0
    assert "| droplet 1 particle, right | 1 | 0.899" in text  # the film as shipped, bit for bit on the CPU
    # the jet 4 dx thick at dx = 10 mm: the wall force of eq. (16) against the steady momentum balance
    jet = next(line for line in text.splitlines() if line.startswith("| 4 | shipped |"))
    f_theory, _, speed, _, p_corner = (float(v) for v in jet.split("|")[3:8])
    assert 0.85 < f_theory < 1.1 and 0.8 < p_corner < 1.2, jet
    assert 0.8 < speed < 1.0                                  # the layer slows on the bed (wall viscosity)
    # h = 1.3 dx: the hydrostatic tank still reads rho g (H - y) within 2 %; the sensitivity has its row
    hyd = next(line for line in text.splitlines() if line.startswith("| hydrostatic: mean abs sensor error | 50 |"))
    assert 0 < float(hyd.split("1.3: ")[1].split()[0]) < 0.02
    assert "| sound speed | 20 (shipped 10) |" in text
    # a second call reuses the runs (the same scene and code)
    capsys.readouterr()
    assert main(["--quick", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "again"),
                 "--only", "energy", "wave"]) == 0
    assert capsys.readouterr().out.count(": reusing ") == 2
    again = (tmp_path / "again" / "REPORT.md").read_text()
    assert row in again and wave in again and "## 3." not in again

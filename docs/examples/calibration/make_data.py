"""Make the worked example's lab files (docs/calibration.md): five tests on a fictitious sand, simulated by gshlab
with known von Wolffersdorff parameters and written as a laboratory's spreadsheet would export them.

Nobody's measurements: the "truth" below is an invented parameter set (PHYSICS §H2's form), the curves are gshlab's,
the scatter is seeded Gaussian noise of a good laboratory (1.5 kPa on q, 0.02 % on the volumetric strain, 3·10⁻⁴ on
the void ratio and 0.02 % on the vertical strain), zero in the first row (the gauges are zeroed at the start, which
is written on the test sheet). Strains are engineering ones (Δh/h₀, ΔV/V₀), as a laboratory reports them; the rows
are spaced as a logger writes them: densely at small strains, sparsely later.

    python docs/examples/calibration/make_data.py      # rewrites the five CSV files beside this script
"""
from pathlib import Path

import numpy as np
import pandas as pd

import gshlab

HERE = Path(__file__).resolve().parent
#: the invented sand
TRUTH = {"phi_c": 32.0, "hs": 3000.0, "n": 0.30, "ed0": 0.50, "ec0": 0.80, "ei0": 0.95, "alpha": 0.16, "beta": 1.2}
#: drained triaxial compression: file, cell pressure p0 [kPa], void ratio after consolidation
TRIAXIALS = (("tx_050kPa.csv", 50.0, 0.60), ("tx_100kPa.csv", 100.0, 0.66), ("tx_300kPa.csv", 300.0, 0.72))
#: oedometers: file, start (axial, radial) stress [kPa], void ratio, unloading to [kPa] or None
OEDOMETERS = (("oed_dense.csv", (25.0, 12.5), 0.62, None), ("oed_loose.csv", (25.0, 12.5), 0.80, 200.0))


def engineering(strain):
    """gshlab's logarithmic strain -> the lab's nominal one (Δh/h0, ΔV/V0), compression positive."""
    return -np.expm1(-np.asarray(strain, float))


def logger_rows(x, n: int) -> np.ndarray:
    """n row indices of a monotone record x, geometrically spaced in x (dense at the start), first and last kept."""
    targets = np.concatenate([[0.0], np.geomspace(x[-1] / 300.0, x[-1], n - 1)])
    return np.unique(np.searchsorted(x, targets).clip(0, len(x) - 1))


def main(out: Path = HERE, seed: int = 2024, truth: dict = TRUTH, triaxials=TRIAXIALS, oedometers=OEDOMETERS) -> None:
    """Write the lab files of ``triaxials`` and ``oedometers`` made with ``truth`` into ``out`` (by default the worked
    example's; benchmarks/calibration_bench.py writes another campaign the same way)."""
    rng = np.random.default_rng(seed)

    def noise(scale, n):
        return np.concatenate([[0.0], rng.normal(0.0, scale, n - 1)])

    for name, p0, e0 in triaxials:
        df = gshlab.triaxial(model="vw", material="karlsruhe", params=truth, p0=p0, e0=e0, axial_strain=0.15,
                             points=600)
        df = df.iloc[logger_rows(df["eps_a"].to_numpy(), 36)].reset_index(drop=True)
        n = len(df)
        pd.DataFrame({
            "Axial strain [%]": (100.0 * engineering(df["eps_a"])).round(4),
            "Deviator stress q [kPa]": (df["q"] + noise(1.5, n)).round(1),
            "Volumetric strain [%] (dilation +)": (-100.0 * engineering(df["eps_v"] + noise(2e-4, n))).round(4) + 0.0,
        }).to_csv(out / name, index=False)
    for name, sigma0, e0, unload in oedometers:
        df = gshlab.oedometer(model="vw", material="karlsruhe", params=truth, sigma0=sigma0, e0=e0,
                              sigma_max=3000.0, unload_to=unload, points=200)
        load = logger_rows(df["sig_a"].to_numpy()[:201], 18)
        unloading = [] if unload is None else np.linspace(200, len(df) - 1, 7)[1:].round()
        rows = np.concatenate([load, unloading]).astype(int)
        df = df.iloc[rows].reset_index(drop=True)
        n = len(df)
        lab = {"Vertical stress [MPa]": (df["sig_a"] / 1000.0).round(5)}
        if unload is None:
            lab["Void ratio [-]"] = (df["e"] + noise(3e-4, n)).round(4)
        else:  # this lab reports the settlement as a vertical strain
            lab["Vertical strain [%]"] = (100.0 * engineering(df["eps_a"] + noise(2e-4, n))).round(4)
        pd.DataFrame(lab).to_csv(out / name, index=False)


if __name__ == "__main__":
    main()

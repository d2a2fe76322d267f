"""Golden runs: a dozen committed runs' metrics, reproduced.

Both engines, both cars, every controller kind, ISO, bump, pothole, cleat and sine
roads, seed 1, 2 s each. Exact under the library versions recorded in the data file
(what validation/constraints.txt installs), within an engine release's measured drift
otherwise (tests/engine_drift.py). After a change that is meant to move numbers,
regenerate with ``python tests/test_golden_runs.py --write`` and say why in the commit.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

import engine_drift
from halfcar_mj.provenance import library_versions
from validation.experiment import RunConfig, simulate

DATA = Path(__file__).parent / "data" / "golden_runs.json"

#: (engine, params, road, controller), each run at every seed of SEEDS.
CASES: tuple[tuple[str, str, str, str], ...] = (
    ("mujoco", "thesis_code", "iso:B", "passive"),
    ("mujoco", "thesis_code", "iso:B", "lqr-ga"),
    ("mujoco", "thesis_code", "iso:C", "lqg"),
    ("mujoco", "thesis_code", "iso:B", "hinf-switch"),
    ("mujoco", "thesis_code", "iso:B", "mpc-preview"),
    ("mujoco", "thesis_code", "iso:C", "smc"),
    ("mujoco", "thesis_code", "iso:B", "rl"),
    ("mujoco", "thesis_code", "bump:height=0.05,length=0.5", "skyhook"),
    ("mujoco", "thesis_code", "pothole:depth=0.05,length=0.3", "lqr-gd"),
    ("mujoco", "thesis_code", "sine:amplitude=0.01,wavelength=5", "hinf-k1"),
    ("mujoco", "realistic", "iso:B", "passive"),
    ("mujoco", "realistic", "iso:B", "lqg"),
    ("mujoco", "realistic", "cleat:height=0.02,length=0.1", "mpc-preview"),
    ("mujoco", "realistic", "iso:D", "groundhook"),
    ("linear", "thesis_code", "iso:B", "lqg"),
    ("linear", "thesis_code", "iso:C", "thesis-hinf-switch"),
)
SEEDS = (1,)
#: Controllers whose arithmetic changed since the runs were recorded, and the relative
#: tolerance that change is held to: the learned policy's tanh is Numba's (the C
#: library's) since its layers became one compiled function shared by the controller
#: and the kernel, no longer NumPy's SIMD loop, which differs in the last bit for about a
#: quarter of inputs.
CHANGED_ARITHMETIC: dict[str, float] = {"rl": 1e-9}
DURATION_S = 2.0
RMS_KEYS = ("rms_sma", "rms_sma_wk", "rms_pitch_rate", "rms_force")
PEAK_KEYS = ("max_susp_defl_front", "max_susp_defl_rear", "max_force", "vdv_driver_seat")


def _key(case: tuple[str, str, str, str], seed: int) -> str:
    return "|".join((*case, str(seed)))


def _metrics(case: tuple[str, str, str, str], seed: int) -> dict[str, float]:
    engine, params, road, controller = case
    m = simulate(RunConfig(engine=engine, params=params, road=road, duration_s=DURATION_S, seed=seed), controller).metrics
    return {k: float(getattr(m, k)) for k in (*RMS_KEYS, *PEAK_KEYS)}


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(DATA.read_text())


@pytest.mark.parametrize("case", CASES, ids=lambda c: "|".join(c))
def test_golden_run_is_reproduced(golden, case):
    recorded = golden["versions"]
    changed = CHANGED_ARITHMETIC.get(case[3], 0.0)
    for seed in SEEDS:
        want, got = golden["runs"][_key(case, seed)], _metrics(case, seed)
        for k in RMS_KEYS:
            rel = max(engine_drift.rtol(recorded), changed)
            assert got[k] == pytest.approx(want[k], rel=rel, abs=1e-300), (seed, k)
        for k in PEAK_KEYS:
            rel = max(engine_drift.rtol(recorded, peak=True), changed)
            assert got[k] == pytest.approx(want[k], rel=rel, abs=1e-300), (seed, k)


def test_the_golden_file_covers_every_case(golden):
    assert set(golden["runs"]) == {_key(c, s) for c in CASES for s in SEEDS}


if __name__ == "__main__" and "--write" in sys.argv:
    runs = {_key(c, s): _metrics(c, s) for c in CASES for s in SEEDS}
    DATA.write_text(json.dumps({"versions": library_versions(), "duration_s": DURATION_S, "runs": runs}, indent=1) + "\n")
    print(f"wrote {DATA}: {len(runs)} runs")

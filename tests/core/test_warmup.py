"""The numba warm-up: it runs the real kernels (a later analysis needs no new compilation) and
starts one background thread per process."""

import numpy as np

from gcs_core import warmup
from gcs_core.stability import _kernels


def test_warm_up_compiles_every_kernel_the_analysis_uses():
    warmup.warm_up()
    kernels = {name: f for name, f in vars(_kernels).items() if hasattr(f, "signatures") and not name.startswith("_")}
    before = {name: len(f.signatures) for name, f in kernels.items()}
    from gcs_core import design, load_project
    from gcs_core.samples import sample_path
    from gcs_core.stability import analyze

    st = analyze(design(load_project(sample_path("vls_yaw"))))
    assert np.all(np.isfinite(st.max_real_pole))
    after = {name: len(f.signatures) for name, f in kernels.items()}
    assert after == before, "the analysis needed a kernel signature the warm-up did not compile"
    assert sum(1 for v in before.values() if v) >= 6


def test_background_warm_up_runs_once_per_process(monkeypatch):
    calls = []
    monkeypatch.setattr(warmup, "warm_up", lambda: calls.append(1) or 0.0)
    monkeypatch.setattr(warmup, "_THREAD", [])
    t1 = warmup.warm_up_in_background()
    t2 = warmup.warm_up_in_background()
    t1.join(10)
    assert t1 is t2 and t1.daemon and calls == [1]

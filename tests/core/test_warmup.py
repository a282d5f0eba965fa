"""The numba warm-up: it runs the real kernels (a later analysis or simulation needs no new
compilation) and starts one background thread per process."""

import subprocess
import sys
import threading
from dataclasses import replace

import numpy as np

from gcs_core import warmup
from gcs_core.simulation import kernel
from gcs_core.stability import discrete_kernels, loop_kernels, polyroots


def test_warm_up_compiles_every_kernel_the_analysis_and_the_simulator_use():
    report = warmup.warm_up()
    assert {k.name for k in report.kernels} == set(warmup.kernel_dispatchers())
    assert report.seconds > 0 and "numba kernels ready" in report.summary()
    kernels = {f"{mod.__name__}.{name}": f for mod in (loop_kernels, polyroots, discrete_kernels, kernel)
               for name, f in vars(mod).items() if hasattr(f, "signatures") and not name.startswith("_")}
    before = {name: len(f.signatures) for name, f in kernels.items()}
    from gcs_core import design, load_project
    from gcs_core.samples import sample_path
    from gcs_core.simulation import RunSet, parse_scenarios, simulate_batch
    from gcs_core.stability import analyze

    project = load_project(sample_path("vls_yaw"))
    design_result = design(project)
    st = analyze(design_result)
    assert np.all(np.isfinite(st.max_real_pole))
    sampled = design(project.updated("controller", {"sample_s": 0.01}))
    assert analyze(sampled, mode_dispersions=False).discrete is not None
    sc = parse_scenarios(design_result.project)[0]
    sim = simulate_batch(design_result, replace(sc, t1=sc.t0 + 0.1),
                         RunSet.from_arrays(M_alpha_scale=np.linspace(0.9, 1.1, 9)))
    assert not sim.diverged.any()
    after = {name: len(f.signatures) for name, f in kernels.items()}
    assert after == before, "a kernel signature was compiled after the warm-up"
    assert sum(1 for v in before.values() if v) >= 7
    assert kernel.advance.signatures, "the warm-up did not run the simulator's kernel"


def test_background_warm_up_runs_once_per_process(monkeypatch):
    calls = []
    monkeypatch.setattr(warmup, "warm_up", lambda: calls.append(1) or 0.0)
    monkeypatch.setattr(warmup, "_THREAD", [])
    monkeypatch.setattr(warmup, "_READY", threading.Event())
    t1 = warmup.warm_up_in_background()
    t2 = warmup.warm_up_in_background()
    t1.join(10)
    assert t1 is t2 and t1.daemon and calls == [1]


def test_no_background_warm_up_after_a_warm_up(monkeypatch):
    """A server warmed up by app/serve_setup.py starts no second warm-up from its first session."""
    monkeypatch.setattr(warmup, "_THREAD", [])
    monkeypatch.setattr(warmup, "_READY", threading.Event())
    warmup.warm_up()
    assert warmup.warm_up_in_background() is None and not warmup._THREAD


def test_gcs_warmup_prints_what_it_compiled_or_loaded(tmp_path):
    """In a fresh process every kernel the warm-up runs is compiled or loaded from the cache, and
    ``gcs warmup`` names each with its cache folder and the time taken."""
    r = subprocess.run([sys.executable, "-m", "gcs_core.cli", "warmup"], cwd=tmp_path, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    summary = lines[-1]
    assert summary.startswith("numba kernels ready in ") and " s: " in summary
    kernel_lines = [ln for ln in lines[:-1] if ln.startswith("  gcs_core.")]
    assert {ln.split(":")[0].strip() for ln in kernel_lines} >= {"gcs_core.simulation.kernel.advance",
                                                                "gcs_core.stability.polyroots.aberth_continuation"}
    assert all(("compiled" in ln or "loaded" in ln) and "[" in ln for ln in kernel_lines)

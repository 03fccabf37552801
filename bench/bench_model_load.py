"""Cost of a model file's first load in a child process (plant/load_probe.py), against the in-process load.

    .venv/bin/python bench/bench_model_load.py

Per example model: the median of 5 child probes (the verdict cache cleared each time: Python's start
plus the model's own imports) and of 5 in-process loads that follow (the probe cached).
"""
import time, statistics
from pathlib import Path
from autoctl.plant import adapter, load_probe
from autoctl.plant.adapter import load_plant
REPO = Path(__file__).resolve().parents[1]
models = [str(REPO / m) for m in ["examples/gas_preheater/gas_preheater_model.py", "examples/quadruple_tank/quadruple_tank_model.py", "examples/wood_berry/wood_berry_model.py"]]
load_plant(models[0])  # imports warm
for m in models:
    probe, plain = [], []
    for _ in range(5):
        load_probe._verified.clear()
        t = time.perf_counter(); load_probe.probe_model_file(Path(m).resolve(), 60); probe.append(time.perf_counter() - t)
        t = time.perf_counter(); load_plant(m); plain.append(time.perf_counter() - t)  # probe cached: the in-process load
    print(f"{Path(m).name:32s} child probe median {statistics.median(probe)*1000:6.0f} ms; in-process load median {statistics.median(plain)*1000:6.0f} ms")

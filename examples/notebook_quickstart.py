"""autoctl in a notebook: load a plant, look at its channels, run a short design, plot, report.

A notebook-style script: each ``# %%`` cell runs on its own in VS Code, Jupyter (via jupytext) or
Spyder, and the whole file runs as a script. The design uses the offline template backend and a
short tuning budget (25 evaluations instead of the default 55), so it finishes in about 20 s.
Outputs go to ``runs/notebook_quickstart/``.

Run from the repository root::

    .venv/bin/python examples/notebook_quickstart.py
"""

# %% Load the source model into a validated plant contract
from pathlib import Path

import autoctl

MODEL = Path("examples/gas_preheater/gas_preheater_model.py")
OUT = Path("runs/notebook_quickstart")

plant = autoctl.load_plant(MODEL)
print(plant.name, "-", plant.description)
print(f"{plant.n_states} states, {plant.n_mvs} MVs, {plant.n_cvs} CVs, "
      f"{plant.n_disturbances} measured disturbances")

# %% Inspect the channels: role, unit, nominal value and how each one is normalized
print(f"{'channel':<8} {'role':<12} {'unit':<6} {'nominal':>12}  normalization")
for c in plant.channels:
    norm = c.normalization.to_dict()
    print(f"{c.name:<8} {c.role:<12} {c.unit:<6} {c.nominal:>12.6g}  {norm['kind']}  ({c.description})")

# %% Design: pairing, controller spec and scenario from the template backend, then BO tuning
result = autoctl.design(plant, backend="template", out_dir=OUT, preset="paper", seed=0, budget=25)
result  # in a notebook this cell renders the baseline/optimized table (DesignResult._repr_html_)

# %% The result table (what the notebook shows, as text)
print(repr(result))
print("pairing:", ", ".join(f"{p.cv}<->{p.mv}" for p in result.pairing.pairs))
print(result.summary_table())
print("evaluations:", len(result.tuning.records), " best: evaluation #", result.tuning.best_index + 1,
      "(index", result.tuning.best_index, "in evidence.json, 0-based)")

# %% Plot one trajectory: the normalized temperature under the baseline and the optimized gains
import sys

import matplotlib

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")  # plain script: write the PNG, do not open a window
import matplotlib.pyplot as plt

cv = "T"
i = result.best.cv_names.index(cv)
fig, ax = plt.subplots(figsize=(8, 3))
ax.plot(result.baseline.t, result.baseline.y_n[:, i], label="baseline (Kp=1, Ki=0.001)", lw=1)
ax.plot(result.best.t, result.best.y_n[:, i], label="optimized", lw=1)
ax.plot(result.best.t, result.best.r_n[:, i], "k--", label="set-point", lw=0.8)
ax.set_xlabel("time [s]")
ax.set_ylabel(f"{cv} (normalized)")
ax.legend(loc="best", fontsize=8)
fig.tight_layout()
fig.savefig(OUT / f"trajectory_{cv}.png", dpi=120)
print("figure:", OUT / f"trajectory_{cv}.png")

# %% Write the report (Markdown and self-contained HTML with the paper's figures and tables)
files = result.write_report()
print("report:", files.markdown, "and", files.html)

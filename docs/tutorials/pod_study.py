# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A small POD study with noise and tip timing
#
# How reliably does the 2x criterion detect a crack 65 mm from the tip across mistuning
# draws, and what do measurement noise and blade tip timing cost? One solve of every disk is
# read by three sensors (exact, white noise, tip timing), so the comparison is paired.
#
# **Size.** 6 mistuning realisations, 3 depths, 2 hold-out healthy disks: 6 + 18 + 2 = 26 solves
# of 30 transient + 8 window periods at 128 samples per period, a few minutes on 2 cores. With
# 6 realisations the rates move in steps of 1/6 and the POD fits are rough (or fail: the
# summary says why). The full study is
# `bladejax montecarlo sweeps/montecarlo.toml`: 200 realisations, 40 hold-out disks, 5 depths,
# four sensors, 1240 solves ([Studies](../studies.md)).
#
# Run it with `jupytext --to ipynb --execute docs/tutorials/pod_study.py`, or build the site with
# `BLADEJAX_DOCS_EXECUTE=true mkdocs build` (every tutorial).

# %%
import jax

jax.config.update("jax_enable_x64", True)
import matplotlib.pyplot as plt
import numpy as np

import bladejax as bj

SIZE = dict(transient_periods=30, window_periods=8, samples_per_period=128)

sensors = [bj.ExactSensor(), bj.WhiteNoise(5e-6), bj.TipTiming.equally_spaced(12, std=5e-6)]
study = bj.montecarlo(bj.Disk(), depths=[0.15e-3, 0.35e-3, 0.7e-3], locations=[0.065],
                      n_seeds=6, n_healthy=2, sensors=sensors, **SIZE)
print(study.summary())

# %% [markdown]
# The population threshold is the 95 % quantile of the uncracked references' 2x indicators;
# with only 6 references it flags 1 of them (16.7 %, not the 5 % target: the quantile of so few
# is coarse), and the hold-out disks measure it out of sample. The per-disk criterion compares
# each disk with its own uncracked state (2x its indicator). Everything the summary prints is
# also in the study's Dataset:

# %%
ds = study.to_xarray()
ds

# %%
depths_mm = np.asarray(study.depths) * 1e3
fig, ax = plt.subplots(figsize=(6, 3.6))
for s, label in enumerate(study.sensor_labels):
    # one colour per sensor; solid: population threshold, dashed: per-disk criterion
    ax.plot(depths_mm, study.detection_rate[s, :, 0], "o-", color=f"C{s}",
            label=f"{label}, population")
    ax.plot(depths_mm, study.detection_rate_per_disk[s, :, 0], "s--", color=f"C{s}", alpha=0.6,
            label=f"{label}, per disk")
ax.set_xlabel("crack depth a (mm)")
ax.set_ylabel("detection rate over 6 realisations")
ax.set_ylim(-0.03, 1.03)
ax.legend(fontsize=7)
plt.show()

# %% [markdown]
# ## The POD fits
#
# Hits and misses against depth are fitted by a log-logistic POD curve (MIL-HDBK-1823A);
# a90 is the depth found 90 % of the time, a90/95 its 95 % upper confidence bound. NaN where a
# fit failed (e.g. every crack found: hits and misses separated).

# %%
table = study.pod_table()
for s, label in enumerate(study.sensor_labels):
    print(f"{label:>24}: a90 per criterion (mm) "
          + ", ".join(f"{1e3 * a:.3f}" for a in np.asarray(table['a90'])[s, :, 0]))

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
# # A depth × location sweep, read with xarray
#
# Three crack depths × three crack locations in blade 1 (index 0), each against the uncracked
# disk of the same seed, solved in one batched call; then read as a labelled xarray Dataset
# and plotted.
#
# **Size.** 3 × 3 cracks + 1 reference = 10 cases of 20 transient + 4 window periods at 64
# samples per period, a few minutes on 2 cores. The full size is `bladejax run`'s: the same
# grid at 50 + 16 periods and 256 samples per period (the library's defaults), whose figures
# are in [Getting started](../getting-started.md); the numbers here are not those.
#
# Run it with `jupytext --to ipynb --execute docs/tutorials/sweep_xarray.py`, or build the site with
# `BLADEJAX_DOCS_EXECUTE=true mkdocs build` (every tutorial).

# %%
import jax

jax.config.update("jax_enable_x64", True)
import matplotlib.pyplot as plt

import bladejax as bj

SIZE = dict(transient_periods=20, window_periods=4, samples_per_period=64)  # full: 50, 16, 256

grid = bj.sweep(bj.Disk(), depths=[0.5e-3, 1.0e-3, 1.5e-3], locations=[0.035, 0.065, 0.085],
                seeds=[0], **SIZE)
grid  # in a notebook: the summary, and the Dataset folded beneath it

# %% [markdown]
# The summary numbers blades 1 … 12, as the figures do; the arrays and the Dataset index them
# 0 … 11 (`blade` coordinate 0 is blade 1).

# %%
ds = grid.to_xarray()
ds

# %% [markdown]
# ## Selecting by label
#
# Depths and locations are coordinates in metres; `harmonic` runs 1 … 5.

# %%
d1x = ds["delta_harmonics"].sel(harmonic=1, seed=0) * 1e3  # mm, dims (depth, location, blade)
d1x.sel(blade=0).to_pandas()  # the cracked blade's change in 1x, depth × location

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
in_mm = d1x.assign_coords(depth=d1x["depth"] * 1e3, location=d1x["location"] * 1e3)
in_mm.sel(blade=0).plot(ax=axes[0], x="location", y="depth", cmap="viridis",
                        cbar_kwargs={"label": "Δ 1x of blade 1 (mm)"})
axes[0].set_xlabel("crack distance from tip l_c (mm)")
axes[0].set_ylabel("crack depth a (mm)")
axes[0].set_title("the cracked blade")
# every blade against location at the deepest crack, a colour of its own (the library's
# palette: tab20's 10 hues, then their light partners)
colours = [plt.cm.tab20(i) for i in [*range(0, 20, 2), *range(1, 20, 2)]]
for b in ds["blade"].values:
    axes[1].plot(in_mm["location"], in_mm.sel(depth=1.5, blade=b), color=colours[b],
                 lw=2.5 if b == 0 else 0.8, label=f"blade {b + 1}")
axes[1].set_xlabel("crack distance from tip l_c (mm)")
axes[1].set_ylabel("Δ 1x peak (mm), a = 1.5 mm")
axes[1].legend(fontsize=6, ncol=3)
plt.show()

# %% [markdown]
# ## Verdicts as data
#
# Detection (2x criterion) and localisation are variables of the Dataset too; the located
# blade is an index, so add 1 for the blade number a person reads.

# %%
(ds["located_by_1x"].sel(seed=0) + 1).to_pandas()

# %%
ds["detected"].sel(seed=0).to_pandas()

# %% [markdown]
# `grid.save("sweep.nc")` writes this Dataset as netCDF; `bj.load("sweep.nc")` reads it back
# into a `SweepResult` ([Reading results with xarray](../how-to/xarray.md)).

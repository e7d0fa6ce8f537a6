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
# # The paper's standard case, end to end
#
# The Table 1 disk of 12 blades with a breathing crack a = 1.3 mm deep, l_c = 65 mm from the
# tip of blade 1 (index 0), one mistuning seed: its mechanics, its steady response with and
# without the crack, and the features that detect and locate the crack.
#
# **Size.** This notebook solves 30 transient + 8 window periods at 256 samples per period, so
# that it runs in a couple of minutes on 2 cores; the full size is the library's default,
# 50 + 16 periods (`bj.simulate(disk, crack)` with no options), whose features are the
# documented ones. Run it with `jupytext --to ipynb --execute docs/tutorials/standard_case.py`,
# or build the site with `BLADEJAX_DOCS_EXECUTE=true mkdocs build`.

# %%
import time

import jax

jax.config.update("jax_enable_x64", True)  # float64 for the physics; before any computation
import matplotlib.pyplot as plt
import numpy as np

import bladejax as bj

SIZE = dict(transient_periods=30, window_periods=8, samples_per_period=256)  # full: 50 + 16

# %% [markdown]
# ## Mechanics (MODEL.md §2–3)
#
# The small public functions give each quantity of the model; MODEL.md quotes
# ξ ≈ 4.50, k_0 ≈ 14557 N/m, k_r ≈ 23260 N/m, ΔC ≈ 8.63e-6 m/N and k_c/k_r ≈ 0.833 for this
# crack.

# %%
disk = bj.Disk()  # Table 1 defaults, SI units
crack = bj.Crack(blade=0, depth=1.3e-3, location=0.065)  # location: distance from the TIP (m)
k_r = bj.rotating_stiffness(disk)
print(f"blade mass m_b            {float(bj.blade_mass(disk)):.5f} kg")
print(f"static stiffness k_0      {float(bj.blade_stiffness(disk)):.0f} N/m")
print(f"centrifugal factor xi     {float(bj.centrifugal_factor(disk)):.3f}")
print(f"rotating stiffness k_r    {float(k_r):.0f} N/m")
print(f"crack flexibility dC      {float(bj.crack_flexibility(disk, crack)):.3e} m/N")
print(f"open crack k_c / k_r      {float(bj.open_crack_stiffness(disk, crack, k_r) / k_r):.4f}")

# %% [markdown]
# Mistuning draws each blade's stiffness from a seed (σ = 1 %):

# %%
k = np.asarray(bj.mistuned_stiffness(disk, 0))
plt.figure(figsize=(6, 2.5))
plt.bar(np.arange(1, 13), (k / float(k_r) - 1) * 100)
plt.xticks(np.arange(1, 13))
plt.xlabel("blade")
plt.ylabel("stiffness − k_r (%)")
plt.title("mistuning, seed 0")
plt.show()

# %% [markdown]
# ## The steady response, with and without the crack
#
# `simulate` integrates from rest through the transient, keeps a window of whole excitation
# periods and reduces it to features. The change a crack makes is always measured against
# the uncracked disk of the **same** mistuning seed.

# %%
t0 = time.perf_counter()
cracked = bj.simulate(disk, crack, seed=0, **SIZE)
healthy = bj.simulate(disk, None, seed=0, **SIZE)
print(f"two cases in {time.perf_counter() - t0:.1f} s (the first includes the compile); "
      f"status: {cracked.message}, {healthy.message}; "
      f"{int(cracked.num_steps)} solver steps for the cracked case")

# %%
period = 2 * np.pi / (disk.engine_order * disk.rpm * 2 * np.pi / 60)
t = (np.asarray(cracked.time) - float(cracked.time[0])) / period
fig, ax = plt.subplots(figsize=(7, 2.8))
ax.plot(t, np.asarray(healthy.blade_displacement)[:, 0] * 1e3, label="no crack")
ax.plot(t, np.asarray(cracked.blade_displacement)[:, 0] * 1e3, label="breathing crack")
ax.set_xlabel("time in the window (excitation periods)")
ax.set_ylabel("blade 1 trunk x_b (mm)")
ax.legend()
plt.show()

# %% [markdown]
# ## Features
#
# Per blade: the amplitude (max − min)/2 and the harmonics 1x … 5x of the trunk displacement
# (metres; shapes (12,) and (12, 5)). The 2x/1x ratio is the detection indicator: the healthy
# disk has a small 2x of its own (the gap law is not odd-symmetric), so the crack is flagged
# when the indicator rises above twice the healthy one.

# %%
ind_c = float(bj.detection_indicator(cracked.harmonics))
ind_h = float(bj.detection_indicator(healthy.harmonics))
print(f"2x/1x: cracked {ind_c:.3e}, healthy {ind_h:.3e}, ratio {ind_c / ind_h:.1f} "
      f"-> {'detected' if ind_c > 2 * ind_h else 'not detected'}")
d_amp = np.asarray(cracked.amplitude - healthy.amplitude)
d_1x = np.asarray(cracked.harmonics[:, 0] - healthy.harmonics[:, 0])
print("located by amplitude: blade", int(np.argmax(np.abs(d_amp))) + 1,
      "| by 1x: blade", int(np.argmax(np.abs(d_1x))) + 1, "(blade 1 carries the crack)")

# %%
blades = np.arange(1, 13)
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.4))
ax1.bar(blades - 0.2, d_amp * 1e3, 0.4, label="Δ amplitude")
ax1.bar(blades + 0.2, d_1x * 1e3, 0.4, label="Δ 1x peak")
ax1.set_xlabel("blade"); ax1.set_ylabel("change (mm)"); ax1.set_xticks(blades); ax1.legend()
orders = np.arange(np.asarray(cracked.spectrum).shape[-1]) / SIZE["window_periods"]
ax2.semilogy(orders[1:], np.asarray(healthy.spectrum)[0, 1:] * 1e3, label="no crack")
ax2.semilogy(orders[1:], np.asarray(cracked.spectrum)[0, 1:] * 1e3, label="breathing crack")
ax2.set_ylim(1e-6, None)
ax2.set_xlabel("frequency / excitation frequency"); ax2.set_ylabel("blade 1 amplitude (mm)")
ax2.legend()
plt.show()

# %% [markdown]
# The crack raises 2x and 4x (the spectrum, right) and changes blade 1's amplitude and 1x
# most (left): the paper's findings of its Figs 15–17 and 19. The same from the command line,
# for a 3 × 3 grid of cracks: `bladejax run` ([Getting started](../getting-started.md)).

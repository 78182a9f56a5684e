"""gaitsynth in twenty lines: the IP's regions, Ranger's controller, a noisy run, one figure.

Run: ``python examples/quickstart.py [--quick]`` (writes quickstart.png and ip-regions.json/.npz
into the current folder).
"""

import sys

import gaitsynth as gs

res = 201 if "--quick" in sys.argv else 1001
regions = gs.controllable(gs.IP2D(), 0.3, resolution=res)      # C_n and C̄_n of the target 0.3 (Sec. 2.7)
print("C_1 =", regions.sets[1], "C_2 =", regions.sets[2], "C_inf =", regions.infinity, f"(n = {regions.converged_at})")

ctx = gs.design_context(gs.ranger(), resolution=min(res, 401))  # Ranger's regions and nominal gait (Sec. 6.1)
controller = gs.thesis_controller(ctx)                          # eq. 6.14, α fitted to the regions
m = gs.controller_metrics(ctx, controller)
print(f"nu_x <= {m.nu_x_max:.3f}, nu_p <= {m.nu_p_max:.3f}, margin {m.margin_min:.4f}, nominal TCOT {m.tcot_nominal:.4f}")

run = gs.simulate(ctx.model, controller, ctx.gait, steps=300, m_v=0.05, seed=1, keep_history=True)
print(f"300 steps with velocity noise ±0.05: failed = {bool(run.failed)}, mean error {float(run.mean_error):.4f}")

ax = regions.plot(control="x")                                  # C̄_n^x in the thesis' layout (Fig. 3.4b)
ax.figure.savefig("quickstart.png", dpi=100)
regions.save("ip-regions")                                      # ip-regions.json + ip-regions.npz
print("reloaded:", gs.load("ip-regions").infinity)

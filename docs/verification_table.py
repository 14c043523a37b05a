"""Print the table of docs/verification.md: each family's worst relative metric error against a
tight solution (reltol 1e-12, abstol 1e-14, step bounded by half the bump's shortest feature),
for a range of tolerances. Run from the repository root: ``python docs/verification_table.py``."""
from dobtune.model.design import CONTROLLERS, FamilyGains
from dobtune.sim.evaluation import evaluate
from dobtune.sim.metrics import compute_metrics
from dobtune.sim.simulate import SimOptions

FAMILIES = ("passive", "backstepping", "skyhook", "skyhook-groundhook", "statefb", "lqr")
TOLERANCES = ((1, 1e-2), (1e-1, 1e-2), (1e-2, 1e-4), (1e-3, 1e-5), (1e-4, 1e-6), (1e-5, 1e-7), (1e-6, 1e-8),
              (1e-7, 1e-9), (1e-8, 1e-10), (1e-10, 1e-12), (1e-5, 1e-10), (1e-8, 1e-4), (1e-8, 1e-6))


def worst(a, b):
    return max(abs(a[k] - b[k]) / max(abs(a[k]), abs(b[k]), 1e-12) for k in a)


def main():
    loops = {}
    for name in FAMILIES:
        fam = CONTROLLERS[name]
        ev = evaluate(name, None if fam.recursion else FamilyGains(name), fam.fixed_coordinates)
        ref = compute_metrics(ev.loop.simulate(ev.gains, SimOptions(reltol=1e-12, abstol=1e-14, max_num_steps=10**6),
                                               fresh=True, max_step=ev.loop.road.shortest_feature / 2))
        loops[name] = (ev.loop, ev.gains, ref)
    print("| reltol | abstol | " + " | ".join(FAMILIES) + " |")
    print("|---" * (len(FAMILIES) + 2) + "|")
    for rt, at in TOLERANCES:
        # SimOptions refuses tolerances looser than 1e-5; object.__new__ + fields measures them anyway
        opts = object.__new__(SimOptions)
        for k, v in zip(("t_end", "dt", "reltol", "abstol", "max_num_steps"), (3.0, 1e-3, rt, at, 100000)):
            object.__setattr__(opts, k, v)
        cells = [f"{worst(compute_metrics(lp.simulate(g, opts, fresh=True)), ref):.1e}" for lp, g, ref in loops.values()]
        print(f"| {rt:g} | {at:g} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()

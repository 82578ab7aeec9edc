"""Report section: the thesis's gaits walked for many steps (impact map and relabeling between steps).

The thesis ends every run at the first foot strike and hopes that "the 4-link can
repeat the step to make a continuous walk" (thesis 4.2). This section runs each
three-constraint thesis scenario for up to ``STEPS`` steps at the thesis's dq1 and
gains, with and without the stance-contact checks, and says how many steps it walks
and why it stops. The constraints are the thesis's, untuned.
"""

from __future__ import annotations

__all__ = ["thesis_walks", "add_walking_section", "STEPS", "WALK_SCENARIOS"]

STEPS = 20
WALK_SCENARIOS = ("thesis-regression", "thesis-lagrange", "thesis-lagrange4")
DQ1 = (0.5, 1.0, 1.5, 2.0)
GAINS = (100.0, 1000.0)


def thesis_walks(steps: int = STEPS) -> list[dict]:
    """One row per (scenario, dq1, gain, stance checks): steps walked, the ending status and message."""
    from ..scenario import load_scenario
    from ..walking import walker_from_scenario

    rows = []
    for name in WALK_SCENARIOS:
        sc = load_scenario(name)
        for dq1 in DQ1:
            for gain in GAINS:
                for check in (True, False):
                    setup = walker_from_scenario(sc, steps=steps, dq1=dq1, gain=gain)
                    setup.walker.check_stance = check
                    res = setup.run()
                    done = [s for s in res.steps if s.status == "foot_strike"]
                    rows.append({"scenario": name, "dq1": dq1, "gain": gain, "stance_checks": check,
                                 "steps": res.steps_completed, "status": res.status, "message": res.message,
                                 "first_step_length": done[0].step_length if done else None})
    return rows


def add_walking_section(doc, log=print) -> list[dict]:
    """Append the section to a report Document; returns the rows."""
    log(f"walking the thesis gaits (up to {STEPS} steps each) ...")
    rows = thesis_walks()
    doc.h(2, "The thesis's gaits over many steps")
    doc.p("Each three-constraint thesis scenario walked for up to "
          f"{STEPS} steps: a step ends at the foot strike, the rigid impact map (Hurmuzlu-Marghitu) gives the"
          " post-impact velocities, the legs are relabeled and the same controller takes the next step"
          " (`underwalk walk SCENARIO --steps N`). With the stance checks, a negative normal force of the"
          " ground on the stance foot (`lift_off`) or friction beyond mu (`slip`) ends the walk; without"
          " them only the kinematics and the impact decide. The constraints are the thesis's, not tuned.")
    table = []
    for r in rows:
        table.append([r["scenario"], f"{r['dq1']:g}", f"{r['gain']:g}", "yes" if r["stance_checks"] else "no",
                      str(r["steps"]), r["status"], r["message"]])
    doc.table(["scenario", "dq1 [rad/s]", "K", "stance checks", "steps walked", "ends with", "why"], table)
    best = max(rows, key=lambda r: r["steps"])
    lifted = sum(1 for r in rows if r["stance_checks"] and r["status"] == "lift_off")
    n_checked = sum(1 for r in rows if r["stance_checks"])
    doc.p(f"The most steps walked: {best['steps']} ({best['scenario']}, dq1 = {best['dq1']:g}, K ="
          f" {best['gain']:g}, stance checks {'on' if best['stance_checks'] else 'off'}). With the stance checks,"
          f" {lifted} of {n_checked} runs end in `lift_off`: the thesis's start (4.27) has the hip swinging"
          " at about -7.9 rad/s, and the torques that enforce the constraints from there pull the stance foot"
          " off the ground. None of the thesis's gaits is periodic (it never asked them to be); periodic gaits"
          " come from `underwalk gait` and, later, the gait designer.")
    return rows

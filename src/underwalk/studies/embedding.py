"""The Acrobot embedding's model-error tolerance, in the ideal loop and in the sampled-data loop.

docs/embedding.md reports that the embedding's step diverges with a 5 % model
error. :func:`embedding_tolerance` measures it: for each tolerance ``tol`` and
each of ``seeds`` seeds, the plant is ``perturbed_plant(nominal, tol, seed)``
(the same plant for both loops) and one step from the reference's start is
simulated with the nominal controller, once continuously
(:func:`underwalk.embedding.run_embedding`, the embedding's own step with its
singularity refinement) and once under :class:`underwalk.hybrid.sampled.SampledPhase`
(rate, sensor and actuator as given) with the same guards; a step that ends in
``foot_strike`` counts as a success.
"""

from __future__ import annotations

import numpy as np

from .. import _validate as V

__all__ = ["embedding_tolerance"]


def embedding_tolerance(tolerances=(0.0, 0.01, 0.02, 0.05), seeds: int = 10, *, rate: float = 1e-3,
                        sensor=None, actuator=None, controller=None, t_max: float = 0.5, progress=None) -> list[dict]:
    """Fraction of perturbed plants on which the embedding's step reaches the foot strike.

    Parameters
    ----------
    tolerances : sequence of float
        Relative model errors (each link parameter x ``1 + U(-tol, tol)``), in [0, 0.5].
    seeds : int
        Plants per tolerance (seeds 0 .. seeds-1), 1..1000.
    rate : float
        Sample period of the sampled loop [s].
    sensor, actuator : optional
        Of the sampled loop (default: ideal).
    controller : EmbeddingController, optional
        Default: ``build_controller()`` (the thesis's embedding).
    t_max : float
        Time limit of the step [s].
    progress : callable, optional
        ``progress(tol, seed, continuous_status, sampled_status)``.

    Returns
    -------
    list of dict
        One row per tolerance: ``tol``, ``continuous`` and ``sampled`` (fractions of foot strikes),
        ``statuses`` (per seed: continuous and sampled status).
    """
    from ..embedding import build_controller, run_embedding
    from ..embedding.simulate import _guards
    from ..hybrid import Settings
    from ..hybrid.sampled import SampledPhase, perturbed_plant

    tols = [V.number(t, f"tolerances[{i}]", lo=0.0, hi=0.5) for i, t in enumerate(tolerances)]
    n_seeds = V.integer(seeds, "seeds", lo=1, hi=1000)
    ctl = controller or build_controller()
    ref = ctl.reference
    q0, dq0 = np.asarray(ref.q_start, float), np.asarray(ref.dq_start, float)
    nominal = ctl.model
    lo, hi = ctl.coords.q2_range
    # the embedding's own step settings (simulate_embedding's defaults): strike window 5 cm, hip 0.3 m,
    # singular below 0.02, rtol = atol = 1e-9, steps <= 1 ms; the range guards watch q2
    guards = _guards(nominal, 0.05, 0.0, 0.3, (lo, hi))
    settings = Settings(rtol=1e-9, atol=1e-9, max_step=1e-3, singular_tol=0.02)
    e2 = np.array([0.0, 1.0, 0.0, 0.0])
    rows = []
    for tol in tols:
        sts = []
        for seed in range(n_seeds):
            plant = perturbed_plant(nominal, tol, seed)
            cont = run_embedding(q0, dq0, controller=ctl, plant=plant, t_max=t_max).status
            samp = SampledPhase(plant, ctl, guards, settings, rate=rate, sensor=sensor, actuator=actuator,
                                phase=e2).run(q0, dq0, t_max).status
            sts.append([cont, samp])
            if progress is not None:
                progress(tol, seed, cont, samp)
        rows.append({"tol": tol, "continuous": sum(c == "foot_strike" for c, _ in sts) / n_seeds,
                     "sampled": sum(s == "foot_strike" for _, s in sts) / n_seeds, "statuses": sts})
    return rows

"""numba kernel of the echo history (:mod:`.echo_history`), beside its numpy twin there.

No ``fastmath``: the comparisons decide which rays may take an echo and must match the twin
exactly. The sums of three products are taken in the order numpy's ``einsum`` takes them
(``(x0 y0 + x2 y2) + x1 y1``) and the origins' gaps in ``norm``'s (``(g0^2 + g1^2) + g2^2``), so
the kernel repeats the twin's arithmetic bit for bit.
"""

from __future__ import annotations

import math

import numba

from safeteleop_gym.sensor_frame import SonarStatus

VALID = int(SonarStatus.VALID)


@numba.njit(cache=True)
def judge_and_record(
    z,
    status,
    origins,
    dirs_w,
    tolerance,
    hist_origin,
    hist_dirs,
    hist_range,
    count,
    cos_half,
    max_range,
    baseline,
    refuted,
):
    """One reading per sonar judged against its history, then recorded; see
    :func:`shields.fastslam.echo_history.judge_and_record_reference` (same arguments, in place)."""
    n_sonars, history = hist_range.shape
    n_rays = refuted.shape[1]
    for s in range(n_sonars):
        for r in range(n_rays):
            refuted[s, r] = False
        zs = z[s]
        if status[s] != VALID or not math.isfinite(zs):
            continue
        n = count[s]
        o0, o1, o2 = origins[s, 0], origins[s, 1], origins[s, 2]
        # The anchor: the newest recorded echo a baseline or more from here.
        j = -1
        for b in range(min(n, history)):
            slot = (n - 1 - b) % history
            g0 = hist_origin[s, slot, 0] - o0
            g1 = hist_origin[s, slot, 1] - o1
            g2 = hist_origin[s, slot, 2] - o2
            if math.sqrt((g0 * g0 + g1 * g1) + g2 * g2) >= baseline:
                j = slot
                break
        if j >= 0:
            tol = tolerance[s]
            a0, a1, a2 = dirs_w[s, 0, 0], dirs_w[s, 0, 1], dirs_w[s, 0, 2]
            rng_j = hist_range[s, j]
            p0, p1, p2 = hist_origin[s, j, 0], hist_origin[s, j, 1], hist_origin[s, j, 2]
            any_refuted = False
            for r in range(n_rays):
                w0 = (p0 + rng_j * hist_dirs[s, j, r, 0]) - o0
                w1 = (p1 + rng_j * hist_dirs[s, j, r, 1]) - o1
                w2 = (p2 + rng_j * hist_dirs[s, j, r, 2]) - o2
                dist = math.sqrt((w0 * w0 + w2 * w2) + w1 * w1)
                inside = (w0 * a0 + w2 * a2) + w1 * a1 >= cos_half[s] * dist and dist < max_range[s]
                # A ray whose earlier point is inside the cone and nearer than the reading by more
                # than the tolerance: nothing stands there now.
                confirmed = inside and abs(zs - dist) <= tol
                refuted[s, r] = not confirmed
                if inside and zs > dist + tol:
                    any_refuted = True
            if not any_refuted:
                for r in range(n_rays):
                    refuted[s, r] = False
        slot = n % history
        for k in range(3):
            hist_origin[s, slot, k] = origins[s, k]
        for r in range(n_rays):
            for k in range(3):
                hist_dirs[s, slot, r, k] = dirs_w[s, r, k]
        hist_range[s, slot] = zs
        count[s] = n + 1

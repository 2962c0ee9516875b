"""The results table every evaluation prints."""
from __future__ import annotations

FLOOR_LABEL = "floor (privileged)"
"""Row name of the privileged planner: how many failures any controller could avoid."""
ANALYTIC_MARK = " [analytic]"
"""Appended to the row name of a controller that uses analytic dynamics (G-PFM)."""


def table(summary: dict, paired: dict | list[dict] | None = None, legend: str = "") -> str:
    """Per controller: failure rate, outcome counts per seed, time to goal, min separation;
    then `legend` (what each row is), notes and the paired tests."""
    head = (f"{'controller':<20} {'failure rate':>16} {'collisions':>11} {'ctrl fail':>10} "
            f"{'timeouts':>9} {'time to goal [s]':>17} {'min sep [m]':>12}")
    lines = [head, "-" * len(head)]
    for c, s in summary.items():
        f = lambda k, p=2: f"{s[k]['mean']:.{p}f} ± {s[k]['std']:.{p}f}"
        lines.append(f"{c:<20} {f('failure_rate'):>16} {s['collisions']['mean']:>11.2f} "
                     f"{s['control_failures']['mean']:>10.2f} {s['timeouts']['mean']:>9.2f} "
                     f"{f('time_to_goal_mean_s', 1):>17} {f('min_separation_mean_m'):>12}")
    lines.append("(means ± std over seeds; counts are per seed)")
    fi = [(c, s_) for c, s_ in summary.items()
          if "forward_invariance" in s_ and s_["forward_invariance"]["mean"] == s_["forward_invariance"]["mean"]]
    if fi:
        m = lambda s_, k, p=3: f"{s_[k]['mean']:.{p}f} ± {s_[k]['std']:.{p}f}"
        lines.append("barrier set: forward invariance (at states the last step judged B > 0, "
                     "some candidate keeps B > 0) / empty feasible sets per 100 decisions: "
                     + "; ".join(f"{c} {m(s_, 'forward_invariance')} / {m(s_, 'empty_per_100', 1)}"
                                 for c, s_ in fi))
    if legend:
        lines.append(legend)
    if FLOOR_LABEL in summary:
        lines.append(f"{FLOOR_LABEL}: true-simulator look-ahead, not a deployable method")
    if any(c.endswith(ANALYTIC_MARK) for c in summary):
        lines.append(f"{ANALYTIC_MARK.strip()}: uses the robot's analytic dynamics (G-PFM, as in the paper)")
    for p in ([paired] if isinstance(paired, dict) else list(paired or [])):
        lines.append(f"{p['first']} vs {p['second']} on the same {p['episodes']} "
                     f"episodes: failures {p['failures'][0]} vs {p['failures'][1]}, "
                     f"only {p['first']} fails {p['only_first_fails']}, only "
                     f"{p['second']} fails {p['only_second_fails']}, exact McNemar "
                     f"p = {p['exact_mcnemar_p']:.3g}")
    return "\n".join(lines)

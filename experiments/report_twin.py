"""The hardware twin's derived tables: barrier trainings, filter settings and training
draws, each row a controller of a committed twin run (docs/runs/<run>/), paired by
(seed, episode) with the exact McNemar test."""
from __future__ import annotations

from statistics import median
from typing import Callable

from experiments.report_common import RUNS, run_episodes, load_json, fmt_p, discordant
from sncbf_mj.evaluation.stats import exact_mcnemar


TWIN_CONTROLLERS = (("sncbf_paper", "_s0", "paper's controller"),
                    ("sncbf", "_margin", "paper's controller, margin tier 0.5"),
                    ("sncbf", "_cbf", "paper's controller, DT-CBF tier (alpha 0.3)"),
                    ("sncbf", "_m1v05", "paper's controller, margin 1.0, viability preference 0.5 s"),
                    ("sncbf", "_s0", "filter over the planner"))
"""(row, run suffix, label): the twin's choice runs per barrier are
`twin_choice_<barrier><suffix>`: `_s0` is `hardware_twin --barrier <one member> --seed 0
--seeds 10 --episodes 5 --no-floor` (rows sncbf_paper and sncbf), `_margin` and `_cbf`
the same with `--composition paper --overrides` the filter's tier (`_m1v05`: margin 1.0
with the 0.5 s viability preference)."""
TWIN_BARRIERS = (("shipped", "contact labels (the shipped seed-0 member)"),
                 ("viab10", "viability labels, H = 10 periods"),
                 ("mine10", "viability labels and mining (30 on-policy episodes of the "
                            "paper's controller per round, labelled alike)"),
                 ("minestrict10", "viability labels and mining under the paper's controller "
                                  "at its strict filter (margin 1.0, 0.5 s viability preference)"),
                 ("grade10", "graded safe margins, H = 10 periods (contact labels; safe pairs "
                             "graded by the escape fraction of the constant-action library)"),
                 ("viab10w128", "viability labels, H = 10 periods, 128-wide encoders and head, "
                                "160 phase-1 epochs"),
                 ("dec", "the decrease term (contact labels; `--decrease-weight 1`)"),
                 ("decbackup", "the decrease term's backup form (contact labels; "
                               "`--decrease-weight 1 --decrease-backup`)"),
                 ("decbackup_onp", "the backup form on the paper's controller's own states "
                                   "(`--decrease-weight 1 --decrease-backup --onpolicy-episodes "
                                   "30 --onpolicy-rule paper`)"),
                 ("decbackup_onpm", "the same, its on-policy episodes under the margin tier "
                                    "at 0.5 (`--onpolicy-rule paper_margin`)"),
                 ("decjoint_onp", "the on-policy backup with the joint target, the best action "
                                  "for both pedestrians of a scene (`--decrease-target joint`)"),
                 ("decagg_onp", "the on-policy backup with the joint target asked of the "
                                "scene's aggregate, min(B(x, h), B(x, h_other)) "
                                "(`--decrease-target aggregate`)"),
                 ("decstop_onp", "the on-policy backup with the stop action's successor as "
                                 "every pedestrian's target (`--decrease-target stop`)"),
                 ("room25_onp", "the on-policy backup trained among its 2 pedestrians in a "
                                "5 m room (`--arena-half-size 2.5`)"),
                 ("deccomp4_onp", "the aggregate target over composed scenes of 6, 4 pedestrians "
                                  "transplanted from other pairs (`--decrease-target aggregate "
                                  "--decrease-composed 4`)"),
                 ("deccomp1_onp", "the same, 1 pedestrian transplanted (scenes of 3; "
                                  "`--decrease-composed 1`)"),
                 ("deccomp2_onp", "the same, 2 pedestrians transplanted (scenes of 4; "
                                  "`--decrease-composed 2`)"),
                 ("decq75_onp", "the on-policy backup with B* the 0.75-quantile of the "
                                "sampled actions' successors, what a quarter of them keeps "
                                "(`--decrease-quantile 0.75`)"),
                 ("decdisc_onp", "the on-policy backup with its discounted target, lambda 0.9 "
                                 "(`--decrease-discount 0.9`)"),
                 ("gradebk_onp", "the on-policy backup with graded safe margins, H = 10 "
                                 "periods (`--grade-viability-horizon 10 --grade-weight 1`)"))
"""(run name, the barrier's training) for `twin_barrier_levers`."""


def _outcomes(run: str, row: str) -> dict:
    """(seed, episode) -> outcome, for one row of a twin run."""
    return {(r["seed"], r["episode"]): r["outcome"] for r in run_episodes(run)
            if r["controller"] == row}


def _counts(outcome: dict) -> dict:
    """Failures, collisions, control failures and timeouts among `outcome`'s episodes."""
    count = {o: sum(v == o for v in outcome.values())
             for o in ("collision", "control_failure", "timeout")}
    return {"failures": sum(v != "goal" for v in outcome.values()), **count}


def _failures(outcome: dict) -> dict:
    """(seed, episode) -> failed."""
    return {k: v != "goal" for k, v in outcome.items()}


def _controller_row(run: str, row: str) -> tuple[dict, str]:
    """(outcome per (seed, episode), the markdown cells failures | collisions | control
    failures | timeouts | forward invariance | empty per 100) of one row of a twin run."""
    outcome = _outcomes(run, row)
    summary = load_json(RUNS / run / "summary.json")["summary"][row]
    count = _counts(outcome)
    fails = count["failures"]
    fi, empty = summary.get("forward_invariance"), summary.get("empty_per_100")
    invariance = (f"{fi['mean']:.3f} ± {fi['std']:.3f} | {empty['mean']:.2f} ± {empty['std']:.2f}"
                  if fi and empty else "- | -")  # runs that predate the measure
    return outcome, (f"{fails} of {len(outcome)} | {count['collision']} | "
                     f"{count['control_failure']} | {count['timeout']} | {invariance}")


def _paired_p(outcome: dict, reference: dict) -> str:
    return fmt_p(exact_mcnemar(*discordant(_failures(outcome), _failures(reference))))


def _discordant_cells(first: dict, second: dict) -> str:
    """`only first fails | only second fails | exact McNemar p` of two failure maps."""
    a, b = discordant(first, second)
    return f"{a} | {b} | {fmt_p(exact_mcnemar(a, b))}"


def twin_barrier_levers() -> str:
    """Per barrier training and controller, one member deployed alone on the twin's choice
    episodes (seeds 0-9 x 5): failures, collisions, control failures, timeouts; the
    learned set's forward invariance and empty feasible sets per 100 decisions (mean ±
    std over seeds); and the exact McNemar p against the first barrier under the same
    controller, paired by (seed, episode)."""
    lines = ["| barrier training | controller | failures | collisions | control failures | "
             "timeouts | forward invariance | empty per 100 | p against the first |",
             "|" + "---|" * 9]
    base: dict[str, dict] = {}
    for barrier, label in TWIN_BARRIERS:
        for row, suffix, controller in TWIN_CONTROLLERS:
            outcome, cells = _controller_row(f"twin_choice_{barrier}{suffix}", row)
            p = _paired_p(outcome, base[controller]) if controller in base else "-"
            base.setdefault(controller, outcome)
            lines.append(f"| {label} | {controller} | {cells} | {p} |")
    return "\n".join(lines) + "\n"


TWIN_PAPER_FILTERS = (
    ("paper", "tier paper (B_agg(x') > 0), l = 128"),
    ("m05", "margin 0.5"),
    ("margin0.9", "margin 0.9"),
    ("margin1.0", "margin 1.0"),
    ("m1l512", "margin 1.0, l = 512"),
    ("m1v03", "margin 1.0, viability preference 0.3 s"),
    ("m1v05", "margin 1.0, viability preference 0.5 s"),
    ("m1v05a16", "margin 1.0, viability preference 0.5 s, 16 continuation actions"),
    ("m1v10", "margin 1.0, viability preference 1.0 s"),
    ("m1v05l512", "margin 1.0, viability preference 0.5 s, l = 512"),
    ("6m1", "6 members (the 3 shipped, viab10, mine10, grade10), margin 1.0"),
    ("6m1v05", "6 members, margin 1.0, viability preference 0.5 s"),
    ("12m", "12 members (the 3 shipped and the 9 of the three training draws), tier paper",
     "sncbf_paper"))
"""(run suffix, the filter's settings[, row]): `twin_choice_ens_<suffix>` is `hardware_twin
--seeds 10 --episodes 5 --no-floor --composition paper --no-ablations --overrides` the
filter, with the shipped 3-member ensemble (`--barrier` the six checkpoints for the
6-member rows); the row is sncbf unless named (`12m`: the default composition's run, whose
sncbf_paper row is the paper's controller)."""


def twin_paper_filters() -> str:
    """The paper's controller (the filter over the goal-distance ranking, the shipped
    ensemble) under each filter setting on the twin's choice episodes (seeds 0-9 x 5),
    paired against tier paper by (seed, episode)."""
    return paired_rows(tuple((f"twin_choice_ens_{suffix}", row[0] if row else "sncbf", label)
                             for suffix, label, *row in TWIN_PAPER_FILTERS),
                       "tier paper", "the filter")


TWIN_PAPER_HEADLINE = (("hardware_twin", "sncbf_paper", "tier paper (the headline run's row)"),
                       ("twin_headline_paper_m1", "sncbf", "margin 1.0"),
                       ("twin_headline_paper_m1v05", "sncbf", "margin 1.0, viability preference 0.5 s"),
                       ("hardware_twin", "sncbf", "for reference: the filter over the planner"),
                       ("hardware_twin", "planner_alone", "for reference: the planner alone"))
"""(run, row, label) for `twin_paper_headline`: the paper's controller with the shipped
ensemble on the headline seeds 10-14 x 50 (`hardware_twin --seed 10 --full --no-floor
--composition paper --no-ablations --overrides` the filter)."""


def paired_rows(entries: tuple[tuple[str, str, str], ...], first: str, what: str) -> str:
    """Each (run, row, label) of a twin run, paired against the first by (seed, episode)."""
    lines = [f"| {what} | failures | collisions | control failures | timeouts | "
             f"forward invariance | empty per 100 | p against {first} |", "|" + "---|" * 8]
    base = None
    for run, row, label in entries:
        outcome, cells = _controller_row(run, row)
        lines.append(f"| {label} | {cells} | {_paired_p(outcome, base) if base else '-'} |")
        base = base or outcome
    return "\n".join(lines) + "\n"


def paired_groups(groups: tuple, first: str, what: str) -> str:
    """`paired_rows` per group, each paired against its own first, as separate tables."""
    return "\n".join(paired_rows(group, first, what) for group in groups)


def twin_paper_headline() -> str:
    """The paper's controller under the chosen filter settings on the headline episodes,
    paired against the headline run's paper's-controller row by (seed, episode)."""
    return paired_rows(TWIN_PAPER_HEADLINE, "tier paper", "controller")


TWIN_STRICT_MINING = (
    ("twin_choice250_shipped_m1v05", "sncbf", "contact labels (the shipped seed-0 member)"),
    ("twin_choice250_minestrict10_m1v05", "sncbf",
     "viability labels and mining under the strict filter"))
"""(run, row, label) for `twin_strict_mining`: one member under the paper's controller at
margin 1.0 with the 0.5 s viability preference, on the choice episodes seeds 0-4 x 50
(`hardware_twin --full --seed 0 --no-floor --composition paper --no-ablations --overrides`
the filter `--barrier` the member)."""


def twin_strict_mining() -> str:
    """The strict-filter mining member against the shipped member, 250 choice episodes."""
    return paired_rows(TWIN_STRICT_MINING, "the first", "barrier training")


TWIN_TRAINING_DRAWS = (("hardware_twin", "the shipped dynamics and members (seeds 0, 1, 2)"),
                       ("twin_train_draw_ts10", "retrained, seeds 10, 11, 12"),
                       ("twin_train_draw_ts20", "retrained, seeds 20, 21, 22"),
                       ("twin_train_draw_ts30", "retrained, seeds 30, 31, 32"))
"""(run, training draw) for `twin_training_draws`: `twin_train_draw_ts<S>` is `hardware_twin
--train --train-seed S --full --seed 10 --no-floor --no-video` (the car's dynamics refitted
and three members trained from scratch with seeds S, S + 1, S + 2, then evaluated on the
headline episodes, seeds 10-14 x 50)."""
TWIN_DRAW_ROWS = ("sncbf", "planner_alone", "sncbf_paper", "spfm", "nominal")


def twin_training_draws() -> str:
    """Per training draw: each row's failures of 250 on the headline episodes (failure
    rate mean ± std over seeds), the exact McNemar p of the filter over the planner against
    the planner alone on the same episodes, and the run's wall time (training included)."""
    lines = ["| training draw | " + " | ".join(TWIN_DRAW_ROWS) +
             " | sncbf vs planner_alone: p | wall |", "|" + "---|" * (len(TWIN_DRAW_ROWS) + 3)]
    for run, label in TWIN_TRAINING_DRAWS:
        summary = load_json(RUNS / run / "summary.json")
        failed = {row: _failures(_outcomes(run, row)) for row in TWIN_DRAW_ROWS}
        cells = []
        for row in TWIN_DRAW_ROWS:
            rate = summary["summary"][row]["failure_rate"]
            cells.append(f"{sum(failed[row].values())} ({rate['mean']:.2f} ± {rate['std']:.2f})")
        p = fmt_p(exact_mcnemar(*discordant(failed["sncbf"], failed["planner_alone"])))
        wall = summary["wall_s"] / 60
        lines.append(f"| {label} | {' | '.join(cells)} | {p} | {wall:.0f} min |")
    return "\n".join(lines) + "\n"


SHIPPED_ENSEMBLE_RUNS = {"_s0": "twin_choice_deployed_ens", "_margin": "twin_choice_ens_m05",
                         "_cbf": "twin_choice_ens_cbf", "_m1v05": "twin_choice_ens_m1v05"}
"""The shipped 3-member ensemble's choice runs, by TWIN_CONTROLLERS suffix."""


def _by_suffix(prefix: str) -> dict:
    """A choice run per TWIN_CONTROLLERS suffix: `<prefix><suffix>`."""
    return {suffix: prefix + suffix for _, suffix, _ in TWIN_CONTROLLERS}


TWIN_BACKUP_DRAWS = (
    ("seed 0", _by_suffix("twin_choice_shipped"), _by_suffix("twin_choice_decbackup_onp")),
    ("seed 1", _by_suffix("twin_choice_s1"), _by_suffix("twin_choice_decbackup_onp_s1")),
    ("seed 2", _by_suffix("twin_choice_s2"), _by_suffix("twin_choice_decbackup_onp_s2")),
    ("the 3-member ensemble", SHIPPED_ENSEMBLE_RUNS, _by_suffix("twin_choice_ens_decbackup_onp")))
"""(draw, the shipped member's runs, the on-policy backup member's runs), each a run per
TWIN_CONTROLLERS suffix."""
TWIN_MARGIN_RULE_DRAWS = (
    ("seed 0", _by_suffix("twin_choice_decbackup_onp"), _by_suffix("twin_choice_decbackup_onpm")),
    ("seed 1", _by_suffix("twin_choice_decbackup_onp_s1"),
     _by_suffix("twin_choice_decbackup_onpm_s1")),
    ("seed 2", _by_suffix("twin_choice_decbackup_onp_s2"),
     _by_suffix("twin_choice_decbackup_onpm_s2")),
    ("the 3-member ensemble", _by_suffix("twin_choice_ens_decbackup_onp"),
     _by_suffix("twin_choice_ens_decbackup_onpm")))
"""(draw, the on-policy backup member's runs, the member whose on-policy episodes run the
paper's controller under the margin tier, `--onpolicy-rule paper_margin`)."""


TWIN_ROOM_DRAWS = (
    ("seed 0", _by_suffix("twin_choice_decbackup_onp"), _by_suffix("twin_choice_room25_onp")),
    ("seed 1", _by_suffix("twin_choice_decbackup_onp_s1"), _by_suffix("twin_choice_room25_onp_s1")),
    ("seed 2", _by_suffix("twin_choice_decbackup_onp_s2"), _by_suffix("twin_choice_room25_onp_s2")),
    ("the 3-member ensemble", _by_suffix("twin_choice_ens_decbackup_onp"),
     _by_suffix("twin_choice_ens_room25_onp")))
"""(draw, the on-policy backup member's runs, the same recipe trained among its 2
pedestrians in a 5 m room, `--arena-half-size 2.5`)."""


def _draw_pairs(draws: tuple, first: str, second: str) -> str:
    """Per draw and controller: failures of 50 for two barriers' runs on the choice
    episodes (seeds 0-9 x 5), the discordant episodes and the exact McNemar p."""
    lines = [f"| draw | controller | {first} | {second} | only {first} fails | "
             f"only {second} fails | p |", "|" + "---|" * 7]
    for draw, a_runs, b_runs in draws:
        for row, suffix, controller in TWIN_CONTROLLERS:
            failed = [_failures(_outcomes(runs[suffix], row)) for runs in (a_runs, b_runs)]
            lines.append(f"| {draw} | {controller} | {sum(failed[0].values())} | "
                         f"{sum(failed[1].values())} | {_discordant_cells(*failed)} |")
    return "\n".join(lines) + "\n"


def twin_backup_draws() -> str:
    """Per training seed (and for the ensemble, the three members' mean B), the shipped
    member against the member trained with the backup form on the paper's controller's own
    states, under each controller, on the choice episodes."""
    return _draw_pairs(TWIN_BACKUP_DRAWS, "shipped", "on-policy backup")


def twin_room_draws() -> str:
    """Per training seed and for the ensemble, the on-policy backup member against the one
    trained in the 5 m room."""
    return _draw_pairs(TWIN_ROOM_DRAWS, "8 m room", "5 m room")


def twin_margin_rule_draws() -> str:
    """Per training seed and for the ensemble, the on-policy backup member against the one
    whose on-policy episodes run the paper's controller under the margin tier at 0.5."""
    return _draw_pairs(TWIN_MARGIN_RULE_DRAWS, "paper rule", "margin rule")


TWIN_BACKUP_ENSEMBLES = (
    ("twin_choice_ens_decbackup_onp_margin", "sncbf", "the 3 on-policy backup members (paper rule)"),
    ("twin_choice_ens_decbackup_onpm_margin", "sncbf", "the 3 margin-rule members"),
    ("twin_choice_ens6_decbackup_margin", "sncbf", "all 6"))
"""(run, row, label): ensembles of the on-policy backup members under the paper's
controller at margin tier 0.5 on the choice episodes (seeds 0-9 x 5)."""


def _against_own(label: str, member: str) -> tuple:
    """(label, the on-policy backup member's choice runs, `member`'s): a seed-0 pairing."""
    return (label, _by_suffix("twin_choice_decbackup_onp"), _by_suffix(f"twin_choice_{member}"))


TWIN_DECREASE_TARGETS = (
    _against_own("seed 0, joint", "decjoint_onp"),
    _against_own("seed 0, aggregate", "decagg_onp"),
    _against_own("seed 0, stop", "decstop_onp"),
    _against_own("seed 0, aggregate over 6 (4 transplanted)", "deccomp4_onp"),
    _against_own("seed 0, aggregate over 3 (1 transplanted)", "deccomp1_onp"),
    _against_own("seed 0, aggregate over 4 (2 transplanted)", "deccomp2_onp"),
    _against_own("seed 0, own, 0.75-quantile", "decq75_onp"),
    _against_own("seed 0, own, discounted (lambda 0.9)", "decdisc_onp"),
    _against_own("seed 0, own, with graded safe margins", "gradebk_onp"))
"""(draw and the second member's change, the on-policy backup member's runs (target "own"),
the member of the same seed and recipe trained with another `--decrease-target`, quantile
or discount, or with graded safe margins beside it)."""


def twin_decrease_targets() -> str:
    """The on-policy backup member (each pedestrian's own best action) against the same
    recipe with one change (TWIN_DECREASE_TARGETS): another decrease target (the joint one
    asked of each B or of the aggregate, the stop action's successor, the aggregate over
    composed scenes), a quantile or discounted target, or graded safe margins beside it."""
    return _draw_pairs(TWIN_DECREASE_TARGETS, "own", "changed")


def twin_failure_onset(run: str, row: str) -> str:
    """When each failure of one row of a twin run analysed with `--analyse-failures`
    became certain: per outcome, its failed episodes by how many decisions before the end
    the privileged planner last found a contact-free plan (0: at the state of the last
    decision itself), those trapped from the start, and those that end within the first
    25 decisions (2.5 s)."""
    found = load_json(RUNS / run / "summary.json")["failure_analysis"][row]["episodes"]
    bins = (("at the last decision", 0, 0), ("1-2 decisions before it", 1, 2),
            ("3-5 before", 3, 5), ("6 or more before", 6, 10 ** 9))
    lines = ["| outcome | failures | " + " | ".join(f"last escape {b[0]}" for b in bins)
             + " | trapped from the start | ending within 25 decisions |",
             "|" + "---|" * (len(bins) + 4)]
    for outcome in sorted({f["outcome"] for f in found}):
        these = [f for f in found if f["outcome"] == outcome]
        before = [f["steps_before_end"] for f in these]
        cells = [sum(b is not None and lo <= b <= hi for b in before) for _, lo, hi in bins]
        lines.append(f"| {outcome.replace('_', ' ')} | {len(these)} | "
                     + " | ".join(map(str, cells)) + f" | {before.count(None)} | "
                     f"{sum(f['steps'] <= 25 for f in these)} |")
    return "\n".join(lines) + "\n"


def twin_empty_sets(runs: tuple[tuple[str, str, str], ...]) -> str:
    """Per (barrier label, twin run analysed with `--analyse-failures`, row): its control
    failures by kind (`evaluation.empty_sets`): composition (each sensed pedestrian alone
    admits an action, none all), single (one alone admits none), or none found (the
    denser sample admits an action the controller's candidates missed); the car's speed,
    the nearest pedestrian, the pedestrians sensed and the largest min_j B_j over the
    denser sample (how far from admitting an action the set was) at the failing decision
    (median, range)."""

    def spread(values, digits: int = 2) -> str:
        return (f"{median(values):.{digits}f} ({min(values):.{digits}f} to "
                f"{max(values):.{digits}f})")

    lines = ["| barrier | kind | control failures | speed [m/s] | nearest pedestrian [m] | "
             "sensed | best action's min_j B_j |", "|---|---|---|---|---|---|---|"]
    for label, run, row in runs:
        found = load_json(RUNS / run / "summary.json")["failure_analysis"][row]["empty_sets"]
        for kind, name in (("composition", "composition"), ("single", "single"),
                           (None, "none: an action admitted at the denser sample")):
            these = [f for f in found["episodes"] if f["kind"] == kind]
            if these:
                lines.append(f"| {label} | {name} | {len(these)} | "
                             f"{spread([f['speed'] for f in these])} | "
                             f"{spread([f['nearest_m'] for f in these])} | "
                             f"{min(f['sensed'] for f in these)}-{max(f['sensed'] for f in these)} | "
                             f"{spread([f['best_common'] for f in these], 3)} |")
    return "\n".join(lines) + "\n"


TWIN_SPEED_CAP = (
    (("twin_choice_ens_decbackup_onp_margin", "sncbf", "margin tier 0.5, no cap"),
     ("twin_choice_ens_decbackup_onp_cap14_margin", "sncbf", "margin tier 0.5, cap 1.4 m/s"),
     ("twin_choice_ens_decbackup_onp_cap10_margin", "sncbf", "margin tier 0.5, cap 1.0 m/s")),
    (("twin_choice_ens_decbackup_onp_s0", "sncbf_paper", "the paper's test, no cap"),
     ("twin_choice_ens_decbackup_onp_cap10_paper", "sncbf", "the paper's test, cap 1.0 m/s")))
"""Per tier, (run, row, label): the three on-policy backup members' ensemble under the
paper's controller with and without `PlannerConfig.speed_cap` (`--overrides '{"planner":
{"speed_cap": c}}'` beside the filter's), on the choice episodes (seeds 0-9 x 5)."""


def twin_speed_cap() -> str:
    """The speed cap, a planner term, under the paper's controller: each tier's rows paired
    against its uncapped first."""
    return paired_groups(TWIN_SPEED_CAP, "no cap", "controller")


TWIN_GRADE_ENSEMBLE = tuple(
    ((f"twin_choice_ens_decbackup_onp{suffix}", row, f"on-policy backup members, {controller}"),
     (f"twin_choice_ens_gradebk_onp{suffix}", row, f"with graded safe margins, {controller}"))
    for row, suffix, controller in
    [c for key in (("sncbf", "_margin"), ("sncbf_paper", "_s0"), ("sncbf", "_s0"))
     for c in TWIN_CONTROLLERS if c[:2] == key])
"""Per controller (the margin tier, the paper's test, the filter over the planner), the
3-member ensembles (seeds 0, 1, 2) of the on-policy backup recipe without and with graded
safe margins (`--grade-viability-horizon 10 --grade-weight 1`), on the choice episodes."""


def twin_grade_ensemble() -> str:
    """The graded-margins ensemble against the on-policy backup ensemble, per controller."""
    return paired_groups(TWIN_GRADE_ENSEMBLE, "the first", "ensemble and controller")


def twin_backup_ensembles() -> str:
    """The backup members' ensembles under the margin tier, paired against the first."""
    return paired_rows(TWIN_BACKUP_ENSEMBLES, "the first", "ensemble")


TWIN_DEPLOYED_CHOICE250 = (
    ("twin_choice250_ens_deployed", "sncbf", "the shipped ensemble, filter over the planner"),
    ("twin_choice250_ens_onpm_deployed", "sncbf", "the margin-rule ensemble, filter over the planner"),
    ("twin_choice250_ens_deployed", "planner_alone", "the planner alone"),
    ("twin_choice250_ens_deployed", "sncbf_paper", "the shipped ensemble, paper's controller"),
    ("twin_choice250_ens_onpm_deployed", "sncbf_paper", "the margin-rule ensemble, paper's controller"))
"""(run, row, label): the deployed composition on the larger choice set, seeds 0-4 x 50
(`hardware_twin --full --seed 0 --no-floor --no-video [--barrier the three members]`)."""


def twin_deployed_choice250() -> str:
    """Whether the margin-rule members replace the shipped ones: paired against the first."""
    return paired_rows(TWIN_DEPLOYED_CHOICE250, "the first", "barrier and controller")


TWIN_BACKUP_HEADLINE = (
    ("paper's controller", ("hardware_twin", "sncbf_paper"), ("twin_headline_onp_paper", "sncbf")),
    ("paper's controller, margin tier 0.5", ("twin_headline_paper_m05", "sncbf"),
     ("twin_headline_onp_paper_m05", "sncbf")))
"""(controller, (shipped ensemble's run, row), (on-policy backup ensemble's run, row)) on
the headline episodes: `hardware_twin --seed 10 --full --no-floor --composition paper
--no-ablations [--overrides the margin tier] [--barrier the three backup members]`."""


def twin_backup_headline() -> str:
    """The shipped ensemble against the three on-policy backup members' ensemble under the
    paper's controller on the headline episodes (seeds 10-14 x 50): failures of 250 each
    (collisions / control failures / timeouts), discordant episodes, exact McNemar p."""
    lines = ["| controller | shipped ensemble | on-policy backup ensemble | only shipped fails | "
             "only backup fails | p |", "|" + "---|" * 6]
    for controller, shipped, backup in TWIN_BACKUP_HEADLINE:
        outcomes = [_outcomes(*entry) for entry in (shipped, backup)]
        cells = []
        for outcome in outcomes:
            n = _counts(outcome)
            cells.append(f"{n['failures']} of {len(outcome)} "
                         f"({n['collision']} / {n['control_failure']} / {n['timeout']})")
        lines.append(f"| {controller} | {cells[0]} | {cells[1]} | "
                     f"{_discordant_cells(*map(_failures, outcomes))} |")
    return "\n".join(lines) + "\n"


TABLES: dict[str, Callable[[], str]] = {
    "twin_backup_headline": twin_backup_headline,
    "twin_backup_draws": twin_backup_draws,
    "twin_margin_rule_draws": twin_margin_rule_draws,
    "twin_backup_ensembles": twin_backup_ensembles,
    "twin_decrease_targets": twin_decrease_targets,
    "twin_room_draws": twin_room_draws,
    "twin_failure_onset": lambda: twin_failure_onset(
        "twin_choice_decbackup_onp_margin_analysed", "sncbf"),
    "twin_empty_sets": lambda: twin_empty_sets((
        ("on-policy backup, seed 0", "twin_choice_decbackup_onp_margin_analysed", "sncbf"),
        ("composed scenes of 6, seed 0", "twin_choice_deccomp4_onp_margin_analysed", "sncbf"),
        ("0.75-quantile target, seed 0", "twin_choice_decq75_onp_margin_analysed", "sncbf"),
        ("discounted target, seed 0", "twin_choice_decdisc_onp_margin_analysed", "sncbf"),
        ("the 3 on-policy backup members, speed cap 1.0 m/s (a planner term)",
         "twin_choice_ens_decbackup_onp_cap10_margin_analysed", "sncbf"))),
    "twin_speed_cap": twin_speed_cap,
    "twin_grade_ensemble": twin_grade_ensemble,
    "twin_deployed_choice250": twin_deployed_choice250,
    "twin_barrier_levers": twin_barrier_levers,
    "twin_paper_filters": twin_paper_filters,
    "twin_paper_headline": twin_paper_headline,
    "twin_training_draws": twin_training_draws,
    "twin_strict_mining": twin_strict_mining,
}
"""Derived-table name -> function, merged into experiments.report_tables.DERIVED."""

"""The report's render layer: Markdown lines (and the figures drawn from the runs' files) from what
:mod:`.load` read and :mod:`.claims` decided. Formatting only: every number comes in as an argument,
every comparison is a claim's."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distnav.errors import DistnavError
from distnav.nav.figures import PLOT_TRIALS
from distnav.runs import EPISODES_NAME
from distnav.train.plot import plot_runs
from distnav.train_config import TrainConfig
from distnav.train.runlog import ROLLING
from experiments.common import RESOLUTION, SELECTORS, DEFAULT_SELECTOR
from experiments.matrix import run_parts, trajectories_png
from experiments.report import claims
from experiments.report.claims import PAPER_TABLE_III, THRESHOLDS, profile_key, trained_on

AUTO = "-auto-regions"
"""The profile suffix of the runs trained with `--regions auto` (`make reproduce ... --regions auto --variant auto-regions`)."""
REBALANCE = "-rebalance"
"""The profile suffix of the runs trained with `--rebalance` (`make reproduce ... --variant rebalance`)."""
UNRECORDED = "not recorded"


# -------------------------------------------------------------------------------------------- cells
def _pct(value) -> str:
    return "N/A" if value is None else f"{100 * value:.0f}%"


def _num(value, spec: str) -> str:
    return "N/A" if value is None else format(value, spec)


def _spread(values: list[float | None], spec: str, scale: float = 1.0) -> str:
    vals = [v * scale for v in values if v is not None]
    if not vals:
        return "N/A"
    if len(vals) == 1:
        return format(vals[0], spec)
    return f"{format(float(np.mean(vals)), spec)} ({format(min(vals), spec)}–{format(max(vals), spec)})"


def _rates(entries: list[dict]) -> str:
    """'100 %' (the mean over seeds)."""
    return f"{np.mean([100 * e['success_rate'] for e in entries]):.0f} %"


def _spls(entries: list[dict]) -> str:
    """'SPL 0.92' or, over seeds, 'per seed 100 and 98 %, SPL 0.92 (0.88–0.96)'."""
    spl = f"SPL {_spread([e['spl'] for e in entries], '.2f')}"
    if len(entries) == 1:
        return spl
    rates = [f"{100 * e['success_rate']:.0f}" for e in entries]
    return f"per seed {', '.join(rates[:-1])} and {rates[-1]} %, {spl}"


def _and(words: list[str]) -> str:
    """'a', 'a and b', 'a, b and c'."""
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} and {words[-1]}"


def _value(value) -> str:
    return format(value, "g") if isinstance(value, float) else str(value)


def _window(windows: list[int]) -> str:
    """'50' or '50 or 100' (the facts' rolling windows, episodes)."""
    return " or ".join(map(str, windows)) if windows else str(ROLLING)


def _thresholds() -> str:
    return " / ".join(f"{100 * t:.0f} %" for t in THRESHOLDS)


def budget_text(record: dict | None) -> str:
    """A run's budget cell: '8m', '800,000 frames', or 'not recorded'."""
    return claims.budget_key(record) or UNRECORDED


def task_title(task: str) -> str:
    return "the real environment" if task == "real" else f"Task {task}"


# -------------------------------------------------------------------------------------------- the profiles
def profiles_sentence() -> str:
    """What each profile sets, from distnav.train_config.PROFILES, and the selector its regional runs get."""
    changes = claims.profile_changes()
    default, *others = changes

    def values(settings: dict) -> str:
        return ", ".join(f"{k} {_value(v)}" for k, v in settings.items())

    said = [f"*{default}* (distnav train's default) = {values(changes[default])}"]
    said += [f"*{p}* = *{default}* with {values(changes[p])}" for p in others]
    selectors = [f"`{kind}` for {p}" for p, kind in SELECTORS.items()]
    return ("Profiles (distnav.train_config.PROFILES; docs/training.md, 'Profiles'): " + "; ".join(said) + ". Selectors "
            f"(`distnav build-db --selector`): {', '.join(selectors)}, `{DEFAULT_SELECTOR}` for the others (the "
            "fine-tuned CNN selector competes with the ones on the embeddings).")


def entry_starts_sentence() -> str:
    """How the training episodes start, per profile (entry_starts)."""
    by_share: dict[float, list[str]] = {}
    for profile, share in claims.entry_starts().items():
        by_share.setdefault(share, []).append(profile)
    said = [f"{'none' if not share else f'{100 * share:.0f} %'} in the {_and(ps)} profile{'s' if len(ps) > 1 else ''}"
            for share, ps in by_share.items()]
    return ("The regional heads are trained from random starts in their regions, the A3C baseline from random "
            "starts in the whole task; a share of the episodes (entry_starts) starts at the region's entry instead "
            f"(for A3C, at the task's start): {', '.join(said)}.")


# -------------------------------------------------------------------------------------------- Table II
def table_ii(data: dict, parts: dict, title: str, intro: str = "", budgets: dict[str, str] | None = None) -> list[str]:
    """Table II with every run as the evaluation printed it (and its budget: ``budgets`` by run folder), the
    reference rows, and the mean over seeds."""
    runs = data["runs"]
    lines = [title, "", *([intro, ""] if intro else []),
             "| profile | run | Success rate | Average hitting times | Average length | SPL | Distance left | Selector accuracy |"
             + (" budget |" if budgets is not None else ""),
             "|---|---|---|---|---|---|---|---|" + ("---|" if budgets is not None else "")]

    def cells(e: dict) -> str:
        return (f"{e['successes']}/{e['trials']} | {_num(e['avg_collisions'], '.2f')} | {_num(e['avg_length'], '.1f')} | "
                f"{_num(e['spl'], '.3f')} | {_num(e['final_distance'], '.1f')} | {_pct(e['selector_accuracy'])}")

    for name, e in runs.items():
        budget = "" if budgets is None else f" {budgets.get(e['run'], UNRECORDED)} |"
        lines.append(f"| {parts[name][0]} | {Path(e['run']).name} | {cells(e)} |{budget}")
    for name, e in data["references"].items():
        lines.append(f"| reference | *{name}* | {cells(e)} |" + (" – |" if budgets is not None else ""))
    lines += ["", "Hitting times (collisions) and length are averaged over successful trials only; distance left "
              "is the geodesic distance to the goal, in actions, where the trials stopped.", ""]

    groups = claims.seed_groups(runs, parts)
    if any(len(g) > 1 for g in groups.values()):
        lines += ["Mean over seeds (min–max):", "",
                  "| profile | method | seeds | Success rate | SPL | Average length | Selector accuracy |",
                  "|---|---|---|---|---|---|---|"]
        for (profile, method), entries in groups.items():
            lines.append(
                f"| {profile} | {method} | {len(entries)} | {_spread([e['success_rate'] for e in entries], '.0f', 100)}% | "
                f"{_spread([e['spl'] for e in entries], '.3f')} | {_spread([e['avg_length'] for e in entries], '.0f')} | "
                f"{_spread([e['selector_accuracy'] for e in entries], '.0f', 100)}"
                f"{'%' if any(e['selector_accuracy'] is not None for e in entries) else ''} |")
        lines.append("")
    return lines


def compute_note(regional: list[dict], a3c: list[dict], facts: dict[str, dict]) -> str:
    """A sentence for a comparison whose runs got different compute (:func:`claims.compute_gap`; '' otherwise)."""
    gap = claims.compute_gap(regional, a3c, facts)
    if gap is None:
        return ""
    where, frames = gap["where"], gap["frames"]
    return (f" Compute: the regional runs trained on {' and '.join(where[0])} and got {frames[0]:,.0f} frames, the A3C "
            f"runs on {' and '.join(where[1])} and got {frames[1]:,.0f} ({frames[1] / frames[0]:.2f}×) in their budget.")


def conclusions(title: str, data: dict, parts: dict, facts: dict[str, dict] | None = None) -> list[str]:
    """One sentence per profile from Table II's numbers: the regional method against A3C (and against
    itself without the auxiliary task, and the compute each got where it differs: ``facts`` of the runs by
    JSON name); a variant (e.g. sparse-split-hall) against its plain profile."""
    groups = claims.method_groups(data["runs"], parts)
    by_folder = {data["runs"][name]["run"]: f for name, f in (facts or {}).items()}
    lines = []
    for profile in sorted({p for p, _ in groups}, key=profile_key):
        regional, a3c = groups.get((profile, "regional")), groups.get((profile, "a3c"))
        noaux = groups.get((profile, "regional-noaux"))
        base = profile.partition("-")[0]
        if regional and a3c:
            text = (f"- **{title}, {profile} profile**: the regional method crosses the route from the start in "
                    f"{_rates(regional)} of the trials ({_spls(regional)}), A3C in {_rates(a3c)} ({_spls(a3c)}): "
                    f"the regional method {claims.verdict([e['success_rate'] for e in regional], [e['success_rate'] for e in a3c])}.")
            if noaux:
                text += f" Without the auxiliary task the regional method crosses in {_rates(noaux)} ({_spls(noaux)})."
            lines.append(text + compute_note(regional, a3c, by_folder))
        elif base != profile:
            for method in ("regional", "regional-noaux"):
                mine, plain = groups.get((profile, method)), groups.get((base, method))
                if mine and plain:
                    lines.append(
                        f"- **{title}, {profile}** (a variant of the {base} profile: other regions or options), "
                        f"{method}: crosses in {_rates(mine)} of the trials ({_spls(mine)}) against {_rates(plain)} "
                        f"({_spls(plain)}) for the {base} profile itself: it "
                        f"{claims.verdict([e['success_rate'] for e in mine], [e['success_rate'] for e in plain], f'the {base} run')}.")
        elif only := regional or noaux:
            lines.append(f"- **{title}, {profile} profile**: regional {_rates(only)} "
                         f"({_spls(only)}); no A3C run to compare.")
    return lines


def failure_table(data: dict, parts: dict, facts: dict) -> list[str]:
    """Where each run's failed trials stopped (region of the last pose), and its weakest head at the end of training."""
    rows, shown = [], []
    for name, e in data["runs"].items():
        failed = e["trials"] - e["successes"]
        if not failed:
            continue
        where = e.get("failed_in")
        where_text = "; ".join(f"{r}: {n}" for r, n in where.items()) if where else "N/A"
        weakest = claims.weakest_head(facts.get(name))
        head = f"{weakest[0]}: {_pct(weakest[1])}" if weakest else "N/A"
        if name in facts and facts[name].get("episodes_error"):
            head = f"N/A ({facts[name]['episodes_error']})"
        elif weakest:
            shown.append(facts[name])
        rows.append(f"| {parts[name][0]} | {Path(e['run']).name} | {failed}/{e['trials']} | "
                    f"{_num(e['final_distance'], '.1f')} | {where_text} | {head} |")
    if not rows:
        return []
    return ["### Where the failed trials stopped", "",
            "The region of the last pose of each failed trial (trials from the task's start), the distance still "
            "to go (actions, mean over all trials), and the run's weakest region head at the end of training "
            f"(rolling success over its last {_window(claims.windows(shown))} training episodes, random starts in "
            "the region).", "",
            "| profile | run | failed | distance left | stopped in (trials) | weakest head at the end |",
            "|---|---|---|---|---|---|", *rows, ""]


WINDOW_NOTE = (f"{claims.WINDOW_BEFORE_RECORDED}: the folders of these runs are gone, and their facts (run_facts.json) "
               "were measured with the report's window of that time; a run whose episodes.csv is here is measured "
               f"over distnav's own rolling window, {ROLLING} episodes (distnav.train.runlog.ROLLING).")


def training_table(runs: dict, parts: dict, facts: dict, budgets: dict[str, str]) -> list[str]:
    """Per run with facts: seed, budget, machine, precision, frames, frames/s, episodes per region and the
    episodes to each of THRESHOLDS rolling success, selector."""
    used = claims.windows(list(facts.values()))
    lines = ["### Training", "",
             f"Episodes to reach {_thresholds()} rolling success (window {_window(used)} episodes of that region"
             + (", per run in its regions' cell" if len(used) > 1 else "")
             + "; random starts in the region, or in the whole task for A3C); '–' = not reached within the budget."
             + (f" Window {WINDOW_NOTE}" if claims.WINDOW_BEFORE_RECORDED in used else ""), "",
             "| profile | run | seed | budget | machine | precision | frames | frames/s | region: episodes (to "
             f"{_thresholds()}) | selector (held-out acc.) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, f in facts.items():
        regions = "; ".join(
            f"{r}: {n:,} ({_num(f['to'].get(r, [None, None])[0], ',d').replace('N/A', '–')} / "
            f"{_num(f['to'].get(r, [None, None])[1], ',d').replace('N/A', '–')})"
            for r, n in f["episodes"].items())
        if len(used) > 1:
            regions += f" (window {claims.window_of(f)})"
        if f.get("episodes_error"):
            regions += f"; {f['episodes_error']}"
        sel = "–"
        if f["selector"]:
            alls = ", ".join(f"{k} {_pct(v)}" for k, v in f["selector"]["all"].items())
            sel = f"{f['selector']['kind']} ({alls})"
        fps = f["frames"] / max(f["elapsed_s"], 1e-9)
        lines.append(f"| {parts[name][0]} | {Path(runs[name]['run']).name} | {f['seed']} | "
                     f"{budgets.get(runs[name]['run'], UNRECORDED)} | {trained_on(f)} | {f.get('precision', 'fp32')} | "
                     f"{f['frames']:,} | {fps:,.0f} | {regions} | {sel} |")
    return lines + [""]


# -------------------------------------------------------------------------------------------- over training time
def curve_section(title: str, data: dict, figure: Path) -> list[str]:
    """The success-against-time figure (drawn to ``figure``) and table from a curve JSON (``distnav curve``)."""
    from distnav.nav.curve import plot_success_against_time

    trials = data["settings"]["trials"]
    points = {name: entry["points"] for name, entry in data["runs"].items() if entry["points"]}
    panels: dict[str, dict[str, list[list[dict]]]] = {}
    for name in sorted(points, key=lambda n: (profile_key(run_parts(n)[0]), run_parts(n)[2])):
        profile, method, _ = run_parts(name)
        panels.setdefault(f"{profile} profile", {}).setdefault(method, []).append(points[name])
    plot_success_against_time(panels, figure, trials)
    lines = ["### Whole-route success against training time", "",
             f"![{title}: whole-route success against training time]({figure.name})", "",
             f"Every run kept a checkpoint each minute of training; each was evaluated from the task's start with "
             f"{trials} trials (at most {data['settings']['max_steps']} actions, actions sampled, evaluation seed "
             f"{data['settings']['seed']}); a regional checkpoint with a selector fit on its own encoder's embeddings "
             "(kNN or MLP, whichever scores better on held-out cells). Lines: mean over the seeds of a method; band: "
             "min–max.", "",
             f"| profile | run | checkpoints | first time at ≥ {THRESHOLDS[-1]:.0%} whole-route success | success at the "
             "last checkpoint |", "|---|---|---|---|---|"]
    for name in sorted(points, key=lambda n: (profile_key(run_parts(n)[0]), run_parts(n)[2],
                                              claims.method_order(run_parts(n)[1]))):
        minute = claims.first_minute(points[name])
        last = points[name][-1]
        lines.append(f"| {run_parts(name)[0]} | {Path(name).name} | {len(points[name])} | "
                     f"{'–' if minute is None else f'{minute:.1f} min'} | {last['successes']}/{last['trials']} at "
                     f"{last['elapsed_s'] / 60:.1f} min |")
    return lines + [""]


def aux_section(parts: dict, facts: dict, runs: dict, curves: dict[str, list[dict]]) -> list[str]:
    """The auxiliary task at equal episodes (episodes to 80 % rolling success per region) and at equal
    wall-clock (minutes to 80 %, whole-route success over time and at the budget, frames/s), in one table."""
    rows, shown = [], []
    for profile in sorted({p for p, _, _ in parts.values()}, key=profile_key):
        members = {m: [n for n in runs if parts[n][:2] == (profile, m) and n in facts]
                   for m in ("regional", "regional-noaux")}
        if not all(members.values()):
            continue
        shown += [facts[n] for names in members.values() for n in names]

        def cell(method: str, value, spec: str) -> str:
            mean, reached, total = claims.mean_reached([value(n) for n in members[method]])
            return ("–" if mean is None else format(mean, spec)) + f" ({reached}/{total})"

        def row(measure: str, value, spec: str) -> str:
            return f"| {profile} | {measure} | {cell('regional', value, spec)} | {cell('regional-noaux', value, spec)} |"

        for region in facts[members["regional"][0]]["episodes"]:
            rows.append(row(f"{region}: episodes to {THRESHOLDS[-1]:.0%}",
                            lambda n, r=region: facts[n]["to"].get(r, [None, None])[-1], ",.0f"))
            rows.append(row(f"{region}: minutes to {THRESHOLDS[-1]:.0%}",
                            lambda n, r=region: claims.minutes_to_last(facts[n], r), ".1f"))
        rows.append(row(f"whole route: minutes to ≥ {THRESHOLDS[-1]:.0%} (checkpoints)",
                        lambda n: claims.first_minute(curves[runs[n]["run"]]) if runs[n]["run"] in curves else None, ".1f"))
        rows.append(row("whole route: Table II success at the budget (%)", lambda n: 100 * runs[n]["success_rate"], ".0f"))
        rows.append(row("frames/s", lambda n: facts[n]["frames"] / max(facts[n]["elapsed_s"], 1e-9), ",.0f"))
    if not rows:
        return []
    return ["### The auxiliary task, at equal episodes and at equal wall-clock", "",
            f"Per region: the episodes (equal episodes) and the minutes of training (equal wall-clock) to "
            f"{THRESHOLDS[-1]:.0%} rolling success ({_window(claims.windows(shown))}-episode window, random starts in "
            f"the region). Whole route: the minutes to the first kept checkpoint that crosses the route in ≥ "
            f"{THRESHOLDS[-1]:.0%} of its trials (the figure above), and Table II's success at the end of the same "
            "budget. Each cell: the mean over the seeds that got there (how many did, of how many).", "",
            "| profile | measure | with aux | without aux |", "|---|---|---|---|", *rows, ""]


def rebalance_section(parts: dict, facts: dict, runs: dict, options: dict[str, list[str]] | None = None) -> list[str]:
    """The regional method with compute moved to the regions still learning (profile '<P>-rebalance') against the
    fixed split (profile '<P>'), same seed: per region the minutes to 80 % rolling success and the share of the
    frames it got; the minute by which every region got there; Table II at each run's budget. ``options``: the
    `distnav train` options recorded for each variant (by profile), where the facts lack the run's own."""
    lines = []
    for name, base in claims.rebalance_pairs(parts, facts, REBALANCE):
        profile = parts[name][0]
        pair = {"fixed split": facts[base], "rebalanced": facts[name]}

        def minutes(f: dict, region: str) -> str:
            value = claims.minutes_to_last(f, region)
            return "–" if value is None else f"{value:.1f}"

        def share(f: dict, region: str) -> str:
            value = claims.frame_share(f, region)
            return "–" if value is None else f"{100 * value:.0f}%"

        def by(f: dict) -> str:
            value = claims.every_region_by(f)
            return "–" if value is None else f"{value:.1f}"

        rows = [f"| {r} | {minutes(pair['fixed split'], r)} | {minutes(pair['rebalanced'], r)} | "
                f"{share(pair['fixed split'], r)} | {share(pair['rebalanced'], r)} |" for r in facts[base]["episodes"]]
        given = (options or {}).get(profile, [])
        threshold = facts[name].get("rebalance") or claims.option_value(given, "rebalance")
        home = facts[name].get("rebalance_home_every") or claims.option_value(given, "rebalance_home_every")
        home_said = ""
        if home is None:  # neither recorded nor given: distnav train ran it with its default
            home, home_said = TrainConfig().rebalance_home_every, ", distnav train's default"
        rule = (f"`--rebalance {_value(float(threshold))}`: a worker whose region's rolling success (over the last "
                f"{ROLLING} episodes) reaches {float(threshold):.0%} trains the regions below it"
                if threshold is not None else
                "`--rebalance` (its threshold not recorded): a worker whose region's rolling success reaches it "
                "trains the regions below it")
        rule += f" ({int(home) - 1} updates in {int(home)}{home_said})"
        window = _window(claims.windows(list(pair.values())))
        lines += [f"### Compute moved to the regions still learning ({profile} against {profile[: -len(REBALANCE)]})", "",
                  f"{rule}. Per region: minutes of training to {THRESHOLDS[-1]:.0%} rolling success ({window}-episode "
                  "window), and the share of all frames spent on it.", "",
                  f"| region | fixed split: minutes to {THRESHOLDS[-1]:.0%} | rebalanced | fixed split: frames | rebalanced |",
                  "|---|---|---|---|---|", *rows,
                  f"| every region | {by(pair['fixed split'])} | {by(pair['rebalanced'])} | | |", "",
                  f"Whole route (Table II): fixed split {runs[base]['successes']}/{runs[base]['trials']}, SPL "
                  f"{_num(runs[base]['spl'], '.3f')} after {pair['fixed split']['elapsed_s'] / 60:.0f} min; rebalanced "
                  f"{runs[name]['successes']}/{runs[name]['trials']}, SPL {_num(runs[name]['spl'], '.3f')} after "
                  f"{pair['rebalanced']['elapsed_s'] / 60:.0f} min.", ""]
    return lines


def aux_figures(task: str, title: str, runs: dict, parts: dict, facts: dict, results: Path) -> list[str]:
    """Fig. 11–12: per profile, the regional method with and without the auxiliary task, each the mean over
    its seeds with a min–max band, x cut where both converged (or at the paper's 1,200 episodes). Drawn from
    the runs' episodes.csv where every one is here (or no figure is yet); else the figure drawn with them is kept."""
    paired = any(parts[n][1] == "regional-noaux" for n in runs)
    lines = [f"### Training curves{' with and without the auxiliary task' if paired else ''} "
             f"({'Fig. 14' if task == 'real' else 'Fig. 11–12'})", ""]
    for profile in sorted({p for p, _, _ in parts.values()}, key=profile_key):
        names = sorted((n for n in runs if parts[n][0] == profile and parts[n][1] in ("regional", "regional-noaux")),
                       key=lambda n: (parts[n][1], parts[n][2]))
        present = [n for n in names if (Path(runs[n]["run"]) / EPISODES_NAME).is_file()]
        figure = results / f"task{task}_{profile}_aux.png"
        redraw = bool(present) and (len(present) == len(names) or not figure.is_file())
        if not redraw and not figure.is_file():
            continue
        cut, converged = claims.aux_axis([facts[n] for n in names if n in facts])
        if redraw:
            labels = ["with aux" if parts[n][1] == "regional" else "without aux" for n in present]
            try:
                plot_runs([Path(runs[n]["run"]) for n in present], figure, labels, smooth=ROLLING, dpi=70,
                          max_episode=cut, title=f"{title}, {profile} profile")
            except DistnavError as err:  # e.g. no finished episode yet
                lines += [f"*{profile} profile*: no figure ({err}).", ""]
                continue
            window = str(ROLLING)
        else:  # kept: drawn when the facts of its runs were read, with their window
            window = _window(claims.windows([facts[n] for n in names if n in facts]))
        why = (f"1.25 × the last episode at which a region of these runs reached {THRESHOLDS[-1]:.0%} rolling success"
               if converged else f"the paper's x-axis; not every region of these runs reached {THRESHOLDS[-1]:.0%} "
               "rolling success")
        lines += [f"![{title}, {profile} profile: episode length and total reward per region]({figure.name})", "",
                  f"*{profile} profile*: episode length and total reward against episodes, one row per region; each "
                  f"line the mean over its seeds of a {window}-episode rolling mean, the band min–max; the x-axis is "
                  f"cut at {cut:,} episodes ({why}).", ""]
    return lines


def table_iii(data: dict, parts: dict) -> list[str]:
    """The paper's Table III (real environment): success, average hitting times, average length, per run, the paper's row beside."""
    lines = ["### Table III", "",
             "| profile | run | Success rate | Average hitting times | Average length | SPL |", "|---|---|---|---|---|---|"]
    for name, e in sorted(data["runs"].items(), key=lambda kv: (profile_key(parts[kv[0]][0]), parts[kv[0]][2])):
        lines.append(f"| {parts[name][0]} | {Path(e['run']).name} | {e['successes']}/{e['trials']} | "
                     f"{_num(e['avg_collisions'], '.2f')} | {_num(e['avg_length'], '.2f')} | {_num(e['spl'], '.3f')} |")
    paper = PAPER_TABLE_III
    lines += [f"| *the paper* | *Ours (Table III)* | {paper['successes']}/{paper['trials']} | {paper['avg_collisions']:.2f} | "
              f"{paper['avg_length']:.2f} | – |", "",
              "Hitting times and length over successful trials; the paper's row is its real robot's, in the real lab "
              "(ours: the same two regions and step, simulated).", ""]
    return lines


# -------------------------------------------------------------------------------------------- one task
def budget_sentence(grouped: dict[str | None, list[str]]) -> str:
    """'Budget 8m of wall-clock training per run' where every run has one recorded budget, else each budget
    with how many runs had it (:func:`claims.budgets`)."""
    recorded = sorted(k for k in grouped if k is not None)
    if len(recorded) == 1 and None not in grouped:
        only = recorded[0]
        return f"Budget {only} of {'' if 'frames' in only else 'wall-clock '}training per run"
    said = [f"{b} ({len(grouped[b])} run{'s' if len(grouped[b]) > 1 else ''})" for b in recorded]
    if None in grouped:
        n = len(grouped[None])
        said.append(f"{UNRECORDED} for {n} run{'s' if n > 1 else ''} (evaluated before the evaluation JSON stored "
                    "budgets, their folders and facts gone)")
    return "Budget per run, from each run's own record (Table II's last column): " + ", ".join(said)


def task_section(task: str, data: dict, facts: dict[str, dict], budgets: dict[str, str], ran: list[str],
                 random_data: dict | None, curve: tuple[list[str], dict], aux: list[str],
                 rebalance_options: dict[str, list[str]], figures: set[str]) -> list[str]:
    """One task's section: settings and commands, Table II (Table III for the real environment), training,
    failures, whole-route success against time, the auxiliary task both ways, Fig. 11–12. ``facts``: the
    runs' (by JSON name); ``budgets``: each run's budget text (by run folder; absent: not recorded); ``ran``: the
    commands recorded for the task; ``curve``: (its lines, {run: points}); ``aux``: the Fig. 11–12 lines;
    ``rebalance_options``: the train options recorded per variant profile; ``figures``: the figure files present."""
    settings = data["settings"]
    runs = data["runs"]
    title = task_title(task)
    lines = [f"## {title[0].upper() + title[1:]}" + (" (the paper's Table III)" if task == "real" else ""), ""]
    grouped: dict[str | None, list[str]] = {}
    for name, e in runs.items():
        grouped.setdefault(budgets.get(e["run"]), []).append(name)
    resolutions = sorted({f["resolution"] for f in facts.values()})
    workers = sorted({f["workers"] for f in facts.values()})
    parts = {name: run_parts(e["run"]) for name, e in runs.items()}  # (profile, method, seed) of each run
    seeds = sorted({seed for _, _, seed in parts.values()})
    lines.append(f"{budget_sentence(grouped)}{',' if len(grouped) == 1 else ';'} {', '.join(map(str, workers))} worker "
                 f"processes per run, {', '.join(f'{r}²' for r in resolutions)} images; "
                 f"{settings['trials']} trials per run from the task's start, at most {settings['max_steps']} actions, "
                 f"actions {'sampled' if settings.get('sample', True) else 'taken by argmax'} (evaluation seed "
                 f"{settings['seed']}); "
                 + (f"a regional run acts with the majority of its selector's last {settings['smooth_k']} answers."
                    if settings.get("smooth_k", 1) > 1 else "a regional run acts with its selector's answer for each frame."))
    lines.append("")
    if ran:
        lines += ["The commands that produced these runs and numbers, in order (each skips what is done):", "",
                  "```", *ran, "```", ""]
    recorded = sorted(k for k in grouped if k is not None)
    if len(recorded) > 1:
        lines += [f"The runs have different budgets ({', '.join(recorded)}; per run in Table II): the "
                  "commands above, in order, are the way to the same runs.", ""]
    elif None in grouped:
        lines += ["Not every run's budget is recorded (Table II): the commands above, in order, are the way to the "
                  "same runs.", ""]
    else:
        budget_option = {"real": "--real-budget", "3": "--task3-budget"}.get(task, "--budget")
        lines += [f"In one command: `python -m experiments.reproduce --tasks {task} "
                  f"{budget_option} {recorded[0] if recorded else '8m'} --resolution {resolutions[0] if resolutions else RESOLUTION} "
                  f"--{'seeds' if task == '1' else 'task2-seeds'} {len(seeds)} --trials {settings['trials']}` "
                  "(it trains every configuration with as many seeds as the most-seeded one above).", ""]

    if task == "real":
        lines += table_iii(data, parts)
    missing = [name for name in runs if name not in facts]
    intro = ""
    if missing:
        intro = (f"{len(missing)} of these runs were trained and evaluated in an earlier session with the same "
                 "evaluation settings; their folders are not on this machine, so the training tables below lack "
                 "them (their budgets were not recorded in the evaluation): "
                 + ", ".join(f"{parts[n][0]}/{Path(runs[n]['run']).name}" for n in missing) + ".")
    cells = budgets
    lines += table_ii(data, parts, "### Table II (every run)", intro, cells)
    if random_data is not None:
        random_parts = {name: run_parts(e["run"]) for name, e in random_data["runs"].items()}
        lines += table_ii(
            random_data, random_parts, "### Table II from random starts",
            f"{random_data['settings']['trials']} trials per run from random starts anywhere in the task (poses "
            "that can reach the goal, drawn from the evaluation seed: the same starts for every run), at most "
            f"{random_data['settings']['max_steps']} actions. {entry_starts_sentence()}", cells)

    lines += training_table(runs, parts, facts, cells)
    lines += failure_table(data, parts, facts)
    lines += trajectories(task, title, runs, parts, figures)
    curve_lines, curves = curve
    lines += curve_lines
    lines += aux_section(parts, facts, runs, curves)
    lines += rebalance_section(parts, facts, runs, rebalance_options)
    lines += aux
    return lines


def trajectories(task: str, title: str, runs: dict, parts: dict, present: set[str]) -> list[str]:
    """The figures of the runs' trajectories from the start (each row names its own; rows without one: the
    task's), those of them that are ``present`` (file names)."""
    figures: dict[str, list[str]] = {}
    for name, entry in runs.items():
        figures.setdefault(entry.get("trajectories", trajectories_png(Path("."), task).name), []).append(name)
    lines = []
    for figure, names in figures.items():
        if figure in present:
            shown = ", ".join(f"{parts[n][0]}/{Path(runs[n]['run']).name}" for n in names)
            lines += [f"![{title}: trajectories from the start]({figure})", "",
                      f"The first {PLOT_TRIALS} trials from the task's start of {shown}, on the map; coloured by the "
                      "region whose head acted at each step.", ""]
    return lines


# -------------------------------------------------------------------------------------------- regions found
def regions_lines(data: dict, present: set[str], evaluations: dict[str, tuple[dict, dict | None]]) -> list[str]:
    """Regions found from the geometry against the hand-drawn ones (``data``: RESULTS/regions.json, `python -m
    experiments.regions`): per task the IoU of cells of each hand region with its best match, the mean over
    rooms, and the found regions that span two hand regions; the figures ``present``; and the runs trained on
    the found regions (``evaluations``: per task its start and random-starts JSON)."""
    lines = ["## Regions found from the geometry (`distnav scene regions`)", "",
             "The distance-transform segmentation of Bormann et al. (docs/tasks.md, 'Regions found from the geometry') with its "
             "defaults, against each task's hand-drawn regions: per hand region the IoU of its cells with the found "
             "region that matches it best; a found region *spans* two hand regions when under 90 % of its cells lie in "
             "one. Written by `python -m experiments.regions`.", "",
             "| task | found | cut at | mean IoU | mean IoU, rooms | per hand region: IoU (best match) | spanning two |",
             "|---|---|---|---|---|---|---|"]
    for task, d in data.items():
        per = "; ".join(f"{n} {v['iou']:.2f} ({v['best']})" for n, v in d["per_hand"].items())
        spanning = ", ".join(f"{n} ({100 * d['within'][n]['fraction']:.0f}% in {d['within'][n]['in']})"
                             for n in d["straddling"]) or "none"
        rooms = "–" if d.get("mean_iou_rooms") is None else f"{d['mean_iou_rooms']:.3f}"
        lines.append(f"| {task_title(task)} | {len(d['found'])} | {d['threshold_m']:.2f} m | {d['mean_iou']:.3f} | "
                     f"{rooms} | {per} | {spanning} |")
    lines.append("")
    for task, d in data.items():
        if d["figure"] in present:
            lines += [f"![{task_title(task)}: regions found from the geometry]({d['figure']})", ""]
    return lines + auto_regions_runs(data, evaluations)


def auto_regions_runs(regions: dict, evaluations: dict[str, tuple[dict, dict | None]]) -> list[str]:
    """End to end: the regional method trained on the regions found from the geometry (profile '<P>-auto-regions')
    beside the same run on the hand-drawn regions (profile '<P>', same seed), whole route from the task's start
    and from random starts (``evaluations``: per task its TASK.json and TASK-random.json, None where absent)."""
    rows, trials = [], set()
    for task, (start_data, random_data) in evaluations.items():
        start = start_data["runs"]
        random = random_data["runs"] if random_data else {}
        parts = {name: run_parts(e["run"]) for name, e in start.items()}
        for name, (profile, method, seed) in parts.items():
            if not profile.endswith(AUTO):
                continue
            base = next((n for n, p in parts.items() if p == (profile[: -len(AUTO)], method, seed)), None)
            for label, key in (("hand-drawn", base), (f"found ({len(regions[task]['found'])})", name)):
                if key is None:
                    continue
                e, r = start[key], random.get(key)
                trials.add(e["trials"])
                far = "– | –" if r is None else f"{r['successes']}/{r['trials']} | {_num(r['spl'], '.3f')}"
                if r is not None:
                    trials.add(r["trials"])
                rows.append(f"| {task_title(task)} | {parts[key][0]} | {method}-s{seed} | {label} | "
                            f"{e['successes']}/{e['trials']} | {_num(e['spl'], '.3f')} | {far} | "
                            f"{_num(e['selector_accuracy'], '.1%')} |")
    if not rows:
        return []
    return ["### Trained on the regions found (`distnav train --regions auto`)", "",
            "The regional method on the regions found from the geometry against the same run on the hand-drawn "
            f"regions, same budget and seed: {_and([str(t) for t in sorted(trials)])} trials of the whole route from "
            "the task's start and from random starts; the selector's accuracy along the trajectories from the start.", "",
            "| task | profile | run | regions | success | SPL | success, random starts | SPL | selector |",
            "|---|---|---|---|---|---|---|---|---|", *rows, ""]


# -------------------------------------------------------------------------------------------- bf16 against fp32
def precision_lines(data: dict, facts: dict[str, dict], budgets: dict[str, str]) -> list[str]:
    """bf16 against fp32 (`python -m experiments.precision`): Table II of each run, and what each run got from
    its budget (frames, frames/s): ``facts`` by JSON name, ``budgets`` by run folder."""
    runs = data["runs"]
    parts = {name: run_parts(e["run"]) for name, e in runs.items()}
    trained: dict[str, set[int]] = {}
    for f in facts.values():
        trained.setdefault(f["precision"], set()).add(f["resolution"])
    ways = "; ".join(f"{precision} at {_and([f'{r}²' for r in sorted(sizes)])}"
                     for precision, sizes in sorted(trained.items(), key=lambda item: (item[0] != "fp32", item[0])))
    lines = ["## bf16 against fp32 on Task 1", "",
             f"The regional method, shaped profile, trained at equal wall clock per resolution ({ways}; bf16: "
             "autocast, fp32 weights and optimizer); "
             f"{data['settings']['trials']} trials from the task's start, actions sampled, vote of "
             f"{data['settings'].get('smooth_k', 1)}. The profile column names the precision and resolution.", ""]
    lines += table_ii(data, parts, "### Table II, bf16 and fp32", budgets=budgets)
    lines += ["### What each run got from its budget", "",
              "| run | precision | resolution | budget | trained | frames | frames/s |", "|---|---|---|---|---|---|---|"]
    for name, f in facts.items():
        run = runs[name]["run"]
        lines.append(f"| {parts[name][0]}/{Path(run).name} | {f['precision']} | {f['resolution']}² | "
                     f"{budgets.get(run, UNRECORDED)} | {f['elapsed_s'] / 60:.1f} min | {f['frames']:,} | "
                     f"{f['frames'] / max(f['elapsed_s'], 1e-9):,.0f} |")
    return lines + [""]

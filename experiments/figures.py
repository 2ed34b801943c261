"""`piper-jax figures`: the paper-style figure of each task (one curve per method) and one table
of every method's final success, from the runs a manifest names.

The manifest (`experiments/results/figures.json`) names, per task, the run folder that stands for
each method and the date it ran: RESULTS.md has many runs of one method (settings tried, cards,
paces), and the figures draw one of each. Every other entry of the table is read from the runs'
metrics and configs; the settings columns say where a run's differ from another's (target pace,
mean pull, labelling, critic clip, a budget cut short), so a method that has not run with today's
defaults shows it. An entry's optional `until` (env steps) reads a run that went past the budget as
it was there: its table row and curve stop at that step. Each method keeps its colour in every
task's figure. The table ends with what the protocol (every task and method, 5 seeds, the paper's
budget, today's defaults) still lacks per task, and starts with a methods-by-tasks matrix of
final success, which `--readme` also writes into the README. The paper's own figures are drawn
from the same runs under `paper/`, a panel per task: the success-rate comparison, the
hindsight-relabelling, target-network and dense-reward ablations, and the alpha ablation from the
manifest's optional "alpha" entries (task -> list of {label, variant, run, date},
a curve per label).

    piper-jax figures                     # experiments/results/figures.json, written beside it
    piper-jax figures --manifest M.json --out DIR
    piper-jax figures --readme README.md  # also the README's final-success matrix
"""

from __future__ import annotations

import dataclasses
import json
import os

from experiments import plots, report
from experiments.config_history import config_as_run
from experiments.errors import UsageError

# beside this file, so the command works from any folder of a checkout
DEFAULT_MANIFEST = os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "results", "figures.json"
)


@dataclasses.dataclass(frozen=True)
class Entry:
    """One method's curve on one task: `variant` as found in the metrics of `run`."""

    task: str
    variant: str
    run: str  # the run folder, resolved against the manifest's folder
    date: str
    until: int | None = None  # read the run to this many env steps only (None: to its end)
    label: str | None = None  # the curve's name where it is not the variant (the alpha figure)


def _until(item: dict, run: str, where: str) -> int | None:
    """An entry's `until`, checked: a positive whole number of env steps at or after its
    variant's first evaluation in the run."""
    until = item.get("until")
    if until is None:
        return None
    if isinstance(until, bool) or not isinstance(until, int) or until <= 0:
        raise UsageError(f"{where}: until {until!r} is not a positive whole number of env steps")
    variant = item["variant"]
    if min(r["env_steps"] for r in plots.read_metrics(run) if r["variant"] == variant) > until:
        raise UsageError(f"{where} has no evaluation at or before {until:,} env steps (until)")
    return until


def _read_manifest(path: str) -> dict:
    """The manifest's JSON, checked to hold a "tasks" object."""
    if not os.path.isfile(path):
        raise UsageError(f"{path!r}: no such manifest")
    with open(path) as f:
        try:
            manifest = json.load(f)
        except json.JSONDecodeError as err:
            raise UsageError(f"{path!r}: not JSON ({err})") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("tasks"), dict):
        raise UsageError(f'{path!r}: no "tasks" object (task -> list of entries)')
    return manifest


def _entry(path: str, task: str, item: object, keys: tuple[str, ...]) -> Entry:
    """One manifest item of `task` as an Entry, checked: it has `keys`, its run folder holds
    a run of `task` with rows of its variant, and its `until` is good."""
    if not isinstance(item, dict) or set(keys) - set(item):
        raise UsageError(f"{path!r}: {task} entry {item!r} is not {{{', '.join(keys)}}}")
    root = os.path.dirname(os.path.abspath(path))
    variant, run = item["variant"], os.path.join(root, item["run"])
    where = f"{path!r}: {task}/{variant}: {run!r}"
    if plots.metrics_file(run) is None:
        raise UsageError(f"{where} is no run folder (no metrics.jsonl)")
    if not os.path.isfile(os.path.join(run, "config.json")):
        raise UsageError(f"{where} is no run folder (no config.json)")
    ran = report.read_record(run)["config"]["task"]
    if ran != task:
        raise UsageError(f"{where} is a run of {ran!r}, not {task!r}")
    if variant not in plots.drawn_variants(run):
        raise UsageError(f"{where} holds no {variant!r} rows")
    label = item.get("label") if "label" in keys else None  # a curve's name: alpha entries'
    if label is not None and not (isinstance(label, str) and label):
        raise UsageError(f"{where}: label {label!r} is not a name")
    return Entry(task, variant, run, item["date"], _until(item, run, where), label)


def _items(items: object) -> list:
    return items if isinstance(items, list) else [items]


def load_manifest(path: str) -> list[Entry]:
    """The manifest's entries in its order; a missing run, a variant the run does not hold, a
    method named twice for one task, a bad `until` or one folder read to two different steps is
    a UsageError."""
    entries, read_to = [], {}
    for task, items in _read_manifest(path)["tasks"].items():
        seen = set()
        for item in _items(items):
            entry = _entry(path, task, item, ("variant", "run", "date"))
            if entry.variant in seen:
                raise UsageError(f"{path!r}: {task} names {entry.variant!r} twice")
            seen.add(entry.variant)
            # a figure draws a folder's kept variants to one step
            if read_to.setdefault(entry.run, entry.until) != entry.until:
                raise UsageError(
                    f"{path!r}: {task}/{entry.variant}: {entry.run!r} is read to two "
                    "different steps (until)"
                )
            entries.append(entry)
    return entries


def load_alpha(path: str) -> list[Entry]:
    """The manifest's optional "alpha" entries (task -> list of {label, variant, run, date}):
    the runs of the paper's alpha ablation, one curve per label; a label named twice for one
    task is a UsageError, as is any entry `load_manifest` would refuse."""
    alpha = _read_manifest(path).get("alpha", {})
    if not isinstance(alpha, dict):
        raise UsageError(f'{path!r}: "alpha" is not an object (task -> list of entries)')
    entries = []
    for task, items in alpha.items():
        seen = set()
        for item in _items(items):
            entry = _entry(path, task, item, ("label", "variant", "run", "date"))
            if entry.label in seen:
                raise UsageError(f"{path!r}: alpha/{task} names {entry.label!r} twice")
            seen.add(entry.label)
            entries.append(entry)
    return entries


def _pace(value: str | int) -> str:
    """A target pace as the table writes it: the mode's name, or a number of gradient steps."""
    return value if isinstance(value, str) else f"every {value} updates"


def setting_columns(config: dict, variant: str, hparams: dict | None) -> dict[str, str]:
    """What sets a run of `variant` apart from another: its target paces, its pull on the low
    level's pre-tanh means, its labelling and the clip on the critic that reads its learned (or
    dense) reward, from a config as the run recorded it and the variant's hparams (None: not
    recorded); "-" where the method has no such part."""
    from piper_jax.config import TrainConfig

    parts = TrainConfig(variant=variant)  # which parts the method has, not its settings
    low, high = config.get("polyak_every", "step"), config.get("high_polyak_every")
    high = _pace(low if high is None else high)
    # the low level's (or the flat actor's) pace; RAPS has fixed primitives below its high level
    low = "-" if parts.primitives else _pace(low)
    if parts.hierarchical:
        targets = f"{low} / {high}"
    elif parts.learns_reward:  # a flat preference learner: its reward model's target
        targets = f"{low} / {high} (reward model)"
    else:
        targets = low
    l2, bound = config.get("low_mean_l2", 0.0), config.get("low_mean_l2_bound", 0.0)
    if parts.primitives:
        pull = "-"
    elif not l2:
        pull = "none"
    elif bound:
        pull = f"hinge ({l2:g} beyond {bound:g})"
    else:
        pull = f"L2 {l2:g}"
    if not parts.learns_reward:
        labelling = "-"
    elif hparams is None:  # a folder of several variants from before each one's were written
        labelling = "not recorded"
    else:
        labelling = str(float(f"{float(hparams['pref_relabel_prob']):.3g}"))  # 0.8 in float32
    clip = "-"  # the width of the clip on the critic that reads a learned or dense reward
    if parts.reads_q_clip_scale:
        recorded = config.get("learned_q_clip_scale")
        clip = f"{TrainConfig(variant=variant, learned_q_clip_scale=recorded).q_clip_scale:g}x"
    return {"targets": targets, "mean pull": pull, "labelling": labelling, "critic clip": clip}


def run_settings(entry: Entry) -> dict[str, str]:
    """The entry's `setting_columns` as its run's config.json recorded them, with its budget and
    card."""
    record = report.read_record(entry.run)
    config = config_as_run(record["config"])
    hparams = plots.recorded_hparams(record).get(entry.variant)
    return {
        **setting_columns(config, entry.variant, hparams),
        "budget": config.get("total_env_steps"),
        "card": record.get("device", "?"),
    }


def today_settings(task: str, variant: str) -> dict[str, str]:
    """`setting_columns` of a run of `variant` on `task` started today with the paper's preset, and
    the task's budget: what a row is checked against."""
    from piper_jax.config import default_hparams, task_config

    config = dataclasses.asdict(task_config(task, variant))
    hparams = {"pref_relabel_prob": default_hparams(task, variant).pref_relabel_prob}
    return {**setting_columns(config, variant, hparams), "budget": config["total_env_steps"]}


# The protocol of #8: every task and method, at least this many seeds.
PROTOCOL_SEEDS = 5


def protocol_gaps(rows: list[dict]) -> dict[str, dict]:
    """Per task of the protocol (every task, every variant, `PROTOCOL_SEEDS` seeds, the paper's
    budget, today's defaults): the methods with no run, and for each row that falls short,
    how (each setting that differs from today's, as the run had it; too few seeds; a budget
    cut short)."""
    from piper_jax import VARIANTS
    from piper_jax.config import TASK_PRESETS

    gaps: dict[str, dict] = {}
    for task in TASK_PRESETS:  # the paper's five, in its order
        mine = {r["variant"]: r for r in rows if r["task"] == task}
        differs = {}
        for variant, r in mine.items():
            today, why = today_settings(task, variant), []
            for key, name in (
                ("targets", "targets"),
                ("mean pull", "pull"),
                ("labelling", "labels"),
                ("critic clip", "critic clip"),
            ):
                if r[key] != today[key]:
                    why.append(f"{name} {r[key]}")
            if r["seeds"] < PROTOCOL_SEEDS:
                why.append(f"{r['seeds']} seed" + ("s" if r["seeds"] != 1 else ""))
            if r["env_steps"] < today["budget"]:
                why.append(f"cut at {r['env_steps'] / today['budget']:.0%}")
            if why:
                differs[variant] = why
        missing = [v for v in VARIANTS if v not in mine]
        gaps[task] = {"not run": missing, "differs": differs}
    return gaps


def _summary(entry: Entry, until: int | None) -> list[dict]:
    """`report.summarise`'s rows of the entry's variant in its run, to `until` env steps."""
    return [r for r in report.summarise([entry.run], until) if r["variant"] == entry.variant]


def table_rows(entries: list[Entry]) -> list[dict]:
    """One row per entry: its final success over seeds (each seed's last evaluation, as
    `piper-jax report` computes it, at or before the entry's `until`), env steps (and the
    run's last, `run_env_steps`), training time and settings."""
    rows = []
    for entry in entries:
        (found,) = _summary(entry, entry.until)  # one task per run folder
        (whole,) = _summary(entry, None) if entry.until is not None else (found,)
        rows.append(
            {
                "task": entry.task,
                "variant": entry.variant,
                "seeds": found["seeds"],
                "final_success_mean": found["final_success_mean"],
                "final_success_std": found["final_success_std"],
                "largest_fall_mean": found["largest_fall_mean"],
                "env_steps": found["env_steps"],
                "run_env_steps": whole["env_steps"],
                "wall_time_s": found["wall_time_s"],
                "date": entry.date,
                "run": entry.run,
                **run_settings(entry),
            }
        )
    return rows


def markdown(rows: list[dict], root: str) -> str:
    """As markdown: the methods-by-tasks matrix (`matrix_markdown`), every row with the
    settings it ran with, and what the protocol still lacks; run folders relative to `root`."""
    gaps = protocol_gaps(rows)
    lines = [
        *matrix_markdown(rows, gaps),
        "",
        "Every row, with the settings it ran with:",
        "",
        "| task | method | final success (mean +/- std) | largest fall | seeds | "
        "env steps per seed (budget) | targets (low / high) | mean pull | labelling | "
        "critic clip | card | date | training (s) | run |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        run = os.path.relpath(r["run"], root)
        steps = f"{r['env_steps']:,}"
        if r["env_steps"] < r["run_env_steps"]:  # a longer run read at the entry's `until`
            steps += f" (read there; the run went to {r['run_env_steps']:,})"
        elif r["budget"] and r["env_steps"] < r["budget"]:  # a run its call's time cut short
            steps += f" (cut: {r['env_steps'] / r['budget']:.0%} of {r['budget']:,})"
        lines.append(
            f"| {r['task']} | {r['variant']} | "
            f"{r['final_success_mean']:.2f} +/- {r['final_success_std']:.2f} | "
            f"{r['largest_fall_mean']:.2f} | {r['seeds']} | "
            f"{steps} | {r['targets']} | {r['mean pull']} | {r['labelling']} | "
            f"{r['critic clip']} | {r['card']} | {r['date']} | {r['wall_time_s']:,.0f} | `{run}` |"
        )
    lines += [
        "",
        "Largest fall: how far each seed's success ever fell below its best earlier "
        "evaluation, averaged over seeds (0 for curves that never fall; it sees only the "
        "evaluations, so a dip between two is missed). "
        "Training time is the run's own, after compilation, on a card it may have shared with "
        "other runs (RESULTS.md and BENCHMARKS.md say which); env steps are per seed, the budget "
        "the run asked for (a run stops at the first whole training chunk past it).",
        "",
        *gaps_markdown(gaps),
    ]
    return "\n".join(lines) + "\n"


def gaps_markdown(gaps: dict[str, dict]) -> list[str]:
    """`protocol_gaps` as a markdown table: per task, the methods with no run and those whose
    run falls short of the protocol, with how."""
    today = today_settings("maze", "piper")  # the paces and pull every hierarchy starts with
    lines = [
        f"Against the protocol ({PROTOCOL_SEEDS} seeds, the paper's budget, today's defaults: "
        f"targets {today['targets']}, pull {today['mean pull']}, labels and critic clip as "
        "the variant's default), what each task still lacks; a setting named is the run's where "
        "it differs from today's:",
        "",
        "| task | not run | run, short of the protocol |",
        "|---|---|---|",
    ]
    for task, gap in gaps.items():
        missing = ", ".join(gap["not run"]) or "-"
        differs = "; ".join(f"{v} ({', '.join(why)})" for v, why in gap["differs"].items())
        lines.append(f"| {task} | {missing} | {differs or '-'} |")
    fill = fill_commands(gaps)
    if fill:
        lines += [
            "",
            "The GPU calls that would close them, per task, the methods not run first (a "
            "comma-joined group is one vmapped program; set `REPRODUCE_TIMEOUT` and "
            "`REPRODUCE_MEM` as RESULTS.md's What is next says):",
            "",
            *(f"- `{command}`" for command in fill),
        ]
    return lines


def matrix_markdown(rows: list[dict], gaps: dict[str, dict] | None = None) -> list[str]:
    """Final success at a glance: a row per method (in `piper_jax.VARIANTS`' order), a column
    per task (the paper's order), each cell the row's mean +/- std over seeds; a cell whose run
    falls short of the protocol (`gaps`, by default `protocol_gaps(rows)`) is marked `*`, a
    method not run `-`."""
    from piper_jax import VARIANTS
    from piper_jax.config import TASK_PRESETS

    gaps = protocol_gaps(rows) if gaps is None else gaps
    cells = {(r["task"], r["variant"]): r for r in rows}
    lines = [
        "| method | " + " | ".join(TASK_PRESETS) + " |",
        "|---|" + "---|" * len(TASK_PRESETS),
    ]
    for variant in VARIANTS:
        out = []
        for task in TASK_PRESETS:
            r = cells.get((task, variant))
            if r is None:
                out.append("-")
                continue
            short = "*" if variant in gaps[task]["differs"] else ""
            out.append(f"{r['final_success_mean']:.2f} +/- {r['final_success_std']:.2f}{short}")
        lines.append(f"| {variant} | " + " | ".join(out) + " |")
    return [
        *lines,
        "",
        "Final success of the deterministic policy on fresh episodes, mean +/- std over seeds "
        "(each seed's last evaluation); `*`: the run falls short of the protocol (too few "
        "seeds, a budget cut short or older settings; the protocol table at the end of "
        "`experiments/results/methods.md` says how), `-`: not run.",
    ]


# The README's copy of `matrix_markdown`, between these lines (`piper-jax figures --readme`).
README_START = "<!-- final-success matrix: written by `piper-jax figures --readme README.md` -->"
README_END = "<!-- end of the final-success matrix -->"


def readme_with_matrix(text: str, matrix: list[str]) -> str:
    """`text` with the lines between `README_START` and `README_END` replaced by `matrix`."""
    start, end = text.find(README_START), text.find(README_END)
    if start < 0 or end < start:
        raise UsageError(
            f"the README has no final-success block: put a line {README_START!r} and, below "
            f"it, a line {README_END!r} where the table goes"
        )
    head = text[: start + len(README_START)]
    return head + "\n\n" + "\n".join(matrix) + "\n\n" + text[end:]


def reproduce_groups(variants: list[str]) -> str:
    """`variants` as `gpu_bench.sh reproduce` groups: PIPER and its ablations, which differ only
    in hyper-parameters, vmapped into one program; every other method a process of its own."""
    from piper_jax.config import PIPER_VARIANTS

    piper = [v for v in variants if v in PIPER_VARIANTS]
    return " ".join(([",".join(piper)] if piper else []) + [v for v in variants if v not in piper])


def fill_commands(gaps: dict[str, dict]) -> list[str]:
    """One `gpu_bench.sh reproduce` line per task and kind of gap (methods not run, then runs
    short of the protocol) that would run them at the protocol's size with today's defaults."""
    commands = []
    for kind in ("not run", "differs"):
        for task, gap in gaps.items():
            if gap[kind]:
                groups = reproduce_groups(list(gap[kind]))
                commands.append(f'bash experiments/gpu_bench.sh reproduce {task} "{groups}"')
    return commands


def colours() -> dict[str, str]:
    """variant -> its colour in every figure (matplotlib's tab20 in `piper_jax.VARIANTS`
    order), so a method keeps its colour from one task's figure to the next."""
    from piper_jax import VARIANTS

    try:
        import matplotlib
        import matplotlib.colors
    except ImportError:  # success_plot says so and draws nothing
        return {}
    tab20 = matplotlib.colormaps["tab20"]  # ten hues, each dark then light
    # the ten dark shades first, one hue each, then the light ones
    shade = [(2 * i) % 20 + (2 * i) // 20 for i in range(len(VARIANTS))]
    return {
        v: matplotlib.colors.to_hex(tab20(j % 20)) for v, j in zip(VARIANTS, shade, strict=True)
    }


def write_figures(entries: list[Entry], out: str) -> list[str]:
    """`out/<task>/methods.png` per task, one curve per entry; the paths written (none without
    matplotlib)."""
    written, palette = [], colours()
    for task in dict.fromkeys(e.task for e in entries):
        mine = [e for e in entries if e.task == task]
        only: dict[str, set[str]] = {}
        for e in mine:  # a folder of several vmapped variants may stand for some of them only
            only.setdefault(e.run, set()).add(e.variant)
        until = {e.run: e.until for e in mine if e.until is not None}
        path = os.path.join(out, task, "methods.png")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        title = f"{task}: one run per method (methods.md)"
        drawn = plots.success_plot(
            list(only), path, title=title, only=only, colours=palette, until=until
        )
        if drawn:
            written.append(path)
    return written


# The paper's figures of success curves (its Section 5), one panel per task: the file name
# under `paper/`, the title, and the methods drawn (the alpha ablation's runs are the
# manifest's "alpha" entries).
PAPER_FIGURES = (
    (
        "success_rate_comparison",
        "Success rate comparison",
        ("piper", "piper_no_v", "rflat", "hier", "hac", "dac", "flat", "raps"),
    ),
    ("ablation_no_hr", "Hindsight relabelling ablation", ("piper", "piper_no_hr")),
    ("ablation_target", "Target networks ablation", ("piper", "piper_no_target")),
    ("ablation_dense_reward", "Dense rewards ablation", ("piper", "sac_dense", "pebble_dense")),
)
ALPHA_FIGURE = ("ablation_alpha", "Primitive regularisation weight (alpha) ablation")
TASK_TITLES = {
    "maze": "Maze navigation",
    "pick_place": "Pick and place",
    "push": "Push",
    "hollow": "Hollow",
    "kitchen": "Kitchen",
}


def _tasks_in_order(entries: list[Entry]) -> list[str]:
    """The entries' tasks, the paper's five in its order (`TASK_PRESETS`') first."""
    from piper_jax.config import TASK_PRESETS

    tasks = dict.fromkeys(e.task for e in entries)
    return [t for t in TASK_PRESETS if t in tasks] + [t for t in tasks if t not in TASK_PRESETS]


def _rows(entry: Entry) -> list[dict]:
    """The metrics rows of the entry's variant, to its `until`, named as its curve (its label,
    else its variant)."""
    until = entry.until if entry.until is not None else float("inf")
    return [
        {**r, "variant": entry.label or entry.variant}
        for r in plots.read_metrics(entry.run)
        if r["variant"] == entry.variant and r["env_steps"] <= until
    ]


def figure_panels(
    entries: list[Entry], variants: tuple[str, ...] | None = None
) -> list[tuple[str, list[dict]]]:
    """(task, rows) per task of `entries`, the paper's order: the rows of its entries of
    `variants` (all where None), each read to its `until`, one curve per entry; a task with
    fewer than two such curves compares nothing and is left out."""
    panels = []
    for task in _tasks_in_order(entries):
        mine = [
            e for e in entries if e.task == task and (variants is None or e.variant in variants)
        ]
        if len(mine) >= 2:
            panels.append((task, [r for e in mine for r in _rows(e)]))
    return panels


def write_paper_figures(entries: list[Entry], alpha: list[Entry], out: str) -> list[str]:
    """`out/paper/<name>.png` for each of `PAPER_FIGURES` and for the alpha ablation, where a
    task has two of its curves or more: the paths written (none without matplotlib)."""
    palette = colours()  # each method's colour, as in methods.png; the alpha labels cycle
    figures = [
        (name, title, figure_panels(entries, only), palette) for name, title, only in PAPER_FIGURES
    ]
    figures.append((*ALPHA_FIGURE, figure_panels(alpha), None))
    written = []
    for name, title, panels, curve_colours in figures:
        if not panels:
            continue
        path = os.path.join(out, "paper", f"{name}.png")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        titled = [(TASK_TITLES.get(task, task), rows) for task, rows in panels]
        if plots.panels_plot(titled, path, title, colours=curve_colours):
            written.append(path)
    return written


def run(manifest: str, out: str | None, readme: str | None = None) -> int:
    """Writes the figures (`<task>/methods.png`, `paper/<figure>.png`) and `methods.md` /
    `methods.json` into `out` (the manifest's folder by default) and prints the table; with
    `readme`, rewrites that file's final-success block (`readme_with_matrix`) too."""
    entries, alpha = load_manifest(manifest), load_alpha(manifest)
    out = out or os.path.dirname(os.path.abspath(manifest))
    rows = table_rows(entries)
    text = markdown(rows, out)
    if readme is not None:
        try:
            with open(readme) as f:
                old = f.read()
        except OSError as e:
            raise UsageError(f"cannot read the README {readme}: {e.strerror}") from e
        new = readme_with_matrix(old, matrix_markdown(rows))  # raises before any file is written
        with open(readme, "w") as f:
            f.write(new)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "methods.md"), "w") as f:
        f.write(text)
    with open(os.path.join(out, "methods.json"), "w") as f:
        rel = [{**r, "run": os.path.relpath(r["run"], out)} for r in rows]
        json.dump(rel, f, indent=1)
    written = write_figures(entries, out) + write_paper_figures(entries, alpha, out)
    print(text, end="")
    print(f"wrote {os.path.join(out, 'methods.md')} and {len(written)} figure(s) under {out}")
    return 0

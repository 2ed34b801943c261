"""Success curves in the paper's style: mean +/- std over seeds against environment steps."""

from __future__ import annotations

import gzip
import json
import os
import sys
from collections import defaultdict

import numpy as np

from experiments.config_history import config_as_run

# A run's metrics as training writes them, and as experiments/results/ keeps them (gzip: the
# results travel with every device call, whose working tree may hold 64 MiB).
METRICS_FILES = ("metrics.jsonl", "metrics.jsonl.gz")


def metrics_file(run_dir: str) -> str | None:
    """The path of `run_dir`'s metrics, plain or gzipped; None if it has none."""
    for name in METRICS_FILES:
        path = os.path.join(run_dir, name)
        if os.path.isfile(path):
            return path
    return None


def holds_metrics(files: list[str]) -> bool:
    """Whether a folder listing (as `os.walk` gives it) has a run's metrics."""
    return any(name in files for name in METRICS_FILES)


def read_metrics(run_dir: str) -> list[dict]:
    """The rows of `run_dir/metrics.jsonl` (or of its gzipped `metrics.jsonl.gz`)."""
    path = metrics_file(run_dir)
    if path is None:
        raise FileNotFoundError(os.path.join(run_dir, METRICS_FILES[0]))
    with (gzip.open if path.endswith(".gz") else open)(path, "rt") as f:
        return [json.loads(line) for line in f if line.strip()]


def curves(rows: list[dict]) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """variant -> (env steps, mean success, std success) over seeds."""
    by = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by[r["variant"]][r["env_steps"]].append(r["success"])
    out = {}
    for variant, points in by.items():
        steps = np.array(sorted(points))
        vals = [np.asarray(points[s]) for s in steps]
        out[variant] = (
            steps,
            np.array([v.mean() for v in vals]),
            np.array([v.std() for v in vals]),
        )
    return out


def recorded_hparams(record: dict) -> dict[str, dict]:
    """variant -> the hparams a run record wrote for it: `variant_hparams`, or for a record
    written before that field only the first member's `hparams`."""
    if "variant_hparams" in record:
        return record["variant_hparams"]
    members = record.get("members", [])
    return {members[0][0]: record["hparams"]} if members and "hparams" in record else {}


def settings(run_dir: str, variant: str) -> dict:
    """What a run folder asked of `variant`, less its seeds: the config, the preset, the env's
    settings and the variant's hyper-parameters; {} without config.json."""
    path = os.path.join(run_dir, "config.json")
    if not os.path.isfile(path):
        return {}
    with open(path) as f:
        record = json.load(f)
    config = config_as_run(record["config"]) if "config" in record else {}
    out = {f"config.{k}": v for k, v in config.items() if k != "variant"}
    out.update({f"env.{k}": v for k, v in record.get("env", {}).items()})
    out["preset"] = record.get("preset")
    # The values in force where the folder recorded them for this variant; else only what
    # `--set` changed, absent keys at the variant's defaults.
    hparams = recorded_hparams(record).get(variant)
    out["resolved"] = hparams is not None
    for k, v in (hparams if hparams is not None else record.get("hparam_changes", {})).items():
        out[f"hparams.{k}"] = v
    return out


def drawn_variants(run_dir: str, only: dict[str, set[str]] | None = None) -> list[str]:
    """The variants of a run folder a plot draws: all it holds, or those `only` names for it."""
    held = {r["variant"] for r in read_metrics(run_dir)}
    if only is not None and run_dir in only:
        held &= set(only[run_dir])
    return sorted(held)


def legend_names(
    run_dirs: list[str],
    labels: dict[str, str] | None = None,
    only: dict[str, set[str]] | None = None,
) -> dict:
    """(run folder, variant) -> the curve it joins: the variant, or for a folder given a label
    the label (with the variant after it where the folders of that label hold several); `only`
    keeps some of a folder's variants (a folder of several vmapped variants, one wanted)."""
    labels = labels or {}
    variants = {d: drawn_variants(d, only) for d in run_dirs}
    per_label: dict[str, set] = defaultdict(set)
    for d in run_dirs:
        if d in labels:
            per_label[labels[d]].update(variants[d])
    names = {}
    for d in run_dirs:
        for variant in variants[d]:
            label = labels.get(d)
            if label is None:
                names[d, variant] = variant
            else:
                names[d, variant] = label if len(per_label[label]) == 1 else f"{label}: {variant}"
    return names


def pooling_conflicts(
    run_dirs: list[str],
    labels: dict[str, str] | None = None,
    only: dict[str, set[str]] | None = None,
) -> list[str]:
    """One line per curve whose seeds come from run folders with different settings: a plot
    pools a curve's runs (a variant's, or a label's) into one, which would hide such a
    difference."""
    by_curve: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for (d, variant), name in legend_names(run_dirs, labels, only).items():
        by_curve[name].append((d, variant))
    lines = []
    for name, members in sorted(by_curve.items()):
        dirs = [d for d, _ in members]
        found = [settings(d, variant) for d, variant in members]
        hp = [{k for k in s if k.startswith("hparams.")} for s in found]
        keys = {k for s in found for k in s if k != "resolved" and not k.startswith("hparams.")}
        if len({s.get("resolved") for s in found}) == 1:
            keys |= set.union(*hp)  # all in force, or all changes from the same defaults
        else:  # an old folder of several variants holds only the changes for all but its first
            keys |= set.intersection(*hp)
        differ = [
            k
            for k in sorted(keys)
            if len({json.dumps(s.get(k), sort_keys=True) for s in found}) > 1
        ]
        if differ:
            lines.append(
                f"curve {name!r} pools {len(dirs)} run folders whose settings differ "
                f"({', '.join(differ)}): {', '.join(dirs)}"
            )
    return lines


def _pyplot():
    """matplotlib's pyplot on the file-only backend, or None (said on stdout) without it."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed (pip install 'piper-jax[plot]'): no plot written")
        return None
    return plt


def _steps_label(x: float, _pos: int) -> str:
    """Tick text for an env-step count: 0, 500, 50k, 1.5M (full numbers overlap)."""
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:g}{suffix}"
    return f"{x:g}"


def plotted_rows(
    run_dirs: list[str],
    labels: dict[str, str] | None = None,
    only: dict[str, set[str]] | None = None,
    until: dict[str, int] | None = None,
) -> list[dict]:
    """The metrics rows a plot draws, each with its curve's name as its "variant": of the
    folders `until` names, those at or before its env steps only."""
    names = legend_names(run_dirs, labels, only)
    until = until or {}
    return [
        {**r, "variant": names[d, r["variant"]]}
        for d in run_dirs
        for r in read_metrics(d)
        if (d, r["variant"]) in names and r["env_steps"] <= until.get(d, r["env_steps"])
    ]


def success_plot(
    run_dirs: list[str],
    path: str,
    title: str | None = None,
    labels: dict[str, str] | None = None,
    only: dict[str, set[str]] | None = None,
    colours: dict[str, str] | None = None,
    until: dict[str, int] | None = None,
) -> bool:
    """Writes the success plot of one or more runs, one curve per variant, or per label for
    the folders `labels` names (so runs of one variant with different settings can be drawn
    apart), of the variants `only` keeps where it names a folder, to the env steps `until`
    gives a folder, in the colours `colours` gives a curve (else matplotlib's cycle); False if
    matplotlib is missing."""
    plt = _pyplot()
    if plt is None:
        return False
    for line in pooling_conflicts(run_dirs, labels, only):
        print(
            f"piper-jax: warning: {line}; plot them apart or label them (LABEL=DIR) to compare",
            file=sys.stderr,
        )
    drawn = sorted(curves(plotted_rows(run_dirs, labels, only, until)).items())
    many = len(drawn) > 5  # a legend that would cover the curves goes beside them
    fig, ax = plt.subplots(figsize=(7.5 if many else 5.5, 3.5))
    _draw_curves(ax, drawn, colours)
    if title:
        ax.set_title(title)
    if many:
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize="small")
    else:
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def _draw_curves(ax, drawn: list[tuple], colours: dict[str, str] | None) -> None:
    """Each (name, (steps, mean, std)) of `drawn` as a line and a shaded band on `ax`, in the
    colour `colours` gives its name (else the cycle's, dashed past its end)."""
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    cycle = len(plt.rcParams["axes.prop_cycle"])
    for i, (name, (steps, mean, std)) in enumerate(drawn):
        style = {"color": colours[name]} if colours and name in colours else {}
        if not style and i >= cycle:  # past the cycle's colours a curve is dashed, not a repeat
            style["linestyle"] = "--"
        (line,) = ax.plot(steps, mean, label=name, **style)
        ax.fill_between(
            steps,
            np.clip(mean - std, 0, 1),
            np.clip(mean + std, 0, 1),
            alpha=0.25,
            color=line.get_color(),
        )
    ax.set(xlabel="environment steps (per seed)", ylabel="success rate", ylim=(-0.02, 1.02))
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(_steps_label))
    ax.grid(alpha=0.3)


def panels_plot(
    panels: list[tuple[str, list[dict]]],
    path: str,
    title: str,
    colours: dict[str, str] | None = None,
) -> bool:
    """One figure of side-by-side panels, as the paper lays out its figures (a task each):
    every (panel title, rows) of `panels` drawn as `curves(rows)`, one legend below them for
    every curve named, in `colours` where it names a curve; False if matplotlib is missing."""
    plt = _pyplot()
    if plt is None:
        return False
    drawn = [(panel, sorted(curves(rows).items())) for panel, rows in panels]
    if colours is None:  # one colour per name in every panel, in first-drawn order
        names = dict.fromkeys(name for _, found in drawn for name, _ in found)
        cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        colours = {name: cycle[i % len(cycle)] for i, name in enumerate(names)}
    width = max(3.2 * len(panels), 6.4)  # room for the title and legend over one panel
    fig, axes = plt.subplots(1, len(panels), figsize=(width, 3.2), sharey=True, squeeze=False)
    handles: dict[str, object] = {}
    for ax, (panel, found) in zip(axes[0], drawn, strict=True):
        _draw_curves(ax, found, colours)
        ax.set_title(panel)
        if ax is not axes[0][0]:
            ax.set_ylabel("")
        for handle, name in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(name, handle)
    fig.suptitle(title)
    ncol = max(1, min(len(handles), 8, int(width // 1.6)))  # about 1.6 inches a legend entry
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="lower center",
        ncol=ncol,
        fontsize="small",
        frameon=False,
    )
    legend_rows = -(-len(handles) // ncol)
    fig.tight_layout(rect=(0, 0.02 + 0.07 * legend_rows, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True

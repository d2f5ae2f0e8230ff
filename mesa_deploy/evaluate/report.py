"""The benchmark report: results per scenario (reused when still valid, else evaluated), figures, markdown.

:func:`ensure_results` returns the saved results of a scenario when their fingerprint (scenario, world,
seeds, methods, checkpoint contents, the source of the code computing them) matches the current request, otherwise runs the evaluation and saves
it; :func:`write_report` renders ``docs/benchmark.md`` and ``docs/figures/*.png`` from those results.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..crowd.rollout import Trajectory, rollout
from ..crowd.scenarios import ScenarioConfig, make_episode
from ..crowd.world import WorldConfig
from .cli import resolve_methods
from .methods import LABELS, AliveOnly, MethodSpec, build_policy
from .metrics import EPISODE_COLUMNS, SUMMARY_FIELDS
from .published import PAPER_TABLE_III
from .results import load_columns, load_summary, save_results
from .runner import EvalSpec, evaluate
from .tables import published_table, results_table, stats_table

REPORT_SCENARIOS = ("grouped-10", "grouped-15", "circle-crossing")


@dataclass
class ScenarioResults:
    name: str
    summary: dict[str, Any]
    columns: dict[str, dict[str, np.ndarray]]
    reused: bool
    skipped: list[str]


def ensure_results(
    scenario: str,
    *,
    models: Path,
    episodes: int,
    seed_base: int,
    results_dir: Path,
    rerun: bool = False,
    policies: list[str] | None = None,
    command: str = "",
    **backend: Any,
) -> ScenarioResults:
    """Saved results of ``scenario`` if they match this request (and not ``rerun``), else a fresh evaluation
    of every method that can run (learned ones with a model in ``models``), saved to ``results_dir/scenario``."""
    specs, skipped = resolve_methods(policies, scenario, models, {})
    spec = EvalSpec(ScenarioConfig(name=scenario), tuple(specs), episodes=episodes, seed_base=seed_base)
    folder = Path(results_dir) / scenario
    saved = load_summary(folder)
    if (
        not rerun
        and saved is not None
        and saved.get("fingerprint") == spec.fingerprint()
        and (folder / "episodes.csv").is_file()
    ):
        return ScenarioResults(scenario, saved, load_columns(folder / "episodes.csv"), True, skipped)
    result = evaluate(spec, **backend)
    save_results(result, folder, command)
    return ScenarioResults(
        scenario, load_summary(folder), load_columns(folder / "episodes.csv"), False, skipped
    )


def one_episode(
    scenario: str, seed: int, methods: list[MethodSpec], world: WorldConfig | None = None
) -> dict[str, Trajectory]:
    """Every method on the same seeded episode (the same per-episode computation as the benchmark)."""
    import torch

    world = world or WorldConfig()
    ep = make_episode(ScenarioConfig(name=scenario), seed)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as in the benchmark's workers, so the panel shows the benchmark's episode
    try:
        return {m.label: rollout(world, [ep], AliveOnly(build_policy(m, world))) for m in methods}
    finally:
        torch.set_num_threads(threads)


def _rel(path: Path) -> Path:
    try:
        return Path(path).resolve().relative_to(Path.cwd())
    except ValueError:
        return Path(path)


def model_table(models: Path) -> str:
    """Shipped models: folder, network, training scenario, RL episodes, weights hash (from the checkpoint)."""
    from ..errors import MesaError
    from ..policy.checkpoint import load_checkpoint

    rows = []
    for ckpt in sorted(Path(models).glob("*/best.pt")):
        try:
            _, meta = load_checkpoint(ckpt)
        except MesaError as exc:
            rows.append(f"| {ckpt.parent.name} | unreadable: {exc} | | | | |")
            continue
        train = meta.config.get("train", {}) if isinstance(meta.config, dict) else {}
        scen = train.get("scenario", {}).get("name", "?")
        robot = train.get("world", {}).get("robot", {})
        kin = f"{robot.get('kinematics', '?')} {robot.get('v_pref_mps', '?')} m/s" if robot else "?"
        rows.append(
            f"| {ckpt.parent.name} | {meta.network_name} | {scen} | {kin} | "
            f"{meta.config.get('rl_episode', '?')} | `{meta.weights_sha256[:12]}` |"
        )
    if not rows:
        return f"No models in `{_rel(models)}` yet: only the non-learned methods were evaluated."
    return "\n".join(
        [
            "| model | network | trained on | robot | RL episodes | weights sha256 |",
            "|---|---|---|---|---|---|",
            *rows,
        ]
    )


def _outcomes(methods: dict[str, dict]) -> str:
    lines = []
    for m in methods.values():
        o = m["outcomes"]
        for kind in ("collision", "timeout"):
            seeds = o[kind]
            if seeds:
                lines.append(
                    f"<details><summary>{m['label']}: {len(seeds)} {kind}(s)</summary>\n\n"
                    f"{', '.join(map(str, seeds))}\n\n</details>"
                )
    return "\n".join(lines) if lines else "No collisions or timeouts."


def _eval_command(r: ScenarioResults, results_dir: Path) -> str:
    spec = r.summary["spec"]
    pol = ",".join(m["name"] for m in spec["methods"])
    return (
        f"mesa-deploy eval --scenario {r.name} --policies {pol} --episodes {spec['episodes']} "
        f"--seed-base {spec['seed_base']} --out {results_dir}/{r.name}"
    )


def write_report(
    results: list[ScenarioResults],
    *,
    docs: Path,
    models: Path,
    results_dir: Path,
    command: str,
    panel: dict[str, Trajectory],
    empty: dict[str, Trajectory],
    panel_seed: int,
    panel_scenario: str,
) -> Path:
    """Render ``docs/benchmark.md`` and the figures into ``docs/figures`` (created)."""
    from .figures import deviation_spread, empty_paths, learning_curves, trajectory_panel

    figs = Path(docs) / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    trajectory_panel(panel, figs / "trajectories.png", title=f"{panel_scenario}, test seed {panel_seed}")
    empty_paths(empty, figs / "empty_paths.png")
    grouped = {
        r.name: {
            r.summary["methods"][k]["label"]: np.where(c["success"] == 1, c["deviation_m"], np.nan)
            for k, c in r.columns.items()
        }
        for r in results
        if r.name.startswith("grouped")
    }
    if grouped:
        deviation_spread(grouped, figs / "deviation_spread.png")
    logs = {p.parent.name: p for p in sorted(Path(models).glob("*/log.csv"))}
    curves = learning_curves(logs, figs / "learning_curves.png")
    pngs = sorted(Path(models).glob("*/curves.png"))

    first = results[0].summary["spec"]
    world = first["world"]
    out = [
        "# Benchmark: MeSA and baselines in the crowd world",
        "",
        "Generated by `mesa-deploy report`; do not edit by hand. Regenerate with",
        "",
        "```",
        command,
        "```",
        "",
        f"which reuses `{results_dir}/<scenario>/` when its fingerprint (scenario, world, seeds, methods,",
        "checkpoint contents, the source of `crowd/`, `policy/`, `evaluate/`) matches and otherwise runs, per",
        "scenario, exactly:",
        "",
        "```",
        *(_eval_command(r, results_dir) for r in results),
        "```",
        "",
        (
            "Every method runs on the *same* test episodes (seeds "
            f"[{first['seed_base']}, {first['seed_base'] + first['episodes']}), disjoint from training and validation"
            " seeds); an episode's numbers depend on its seed only, so any backend, worker count or chunk size gives"
            " the same tables. Metric definitions: [metrics.md](metrics.md)."
        ),
        "",
        (
            f"World: {world['robot']['kinematics']} robot, radius {world['robot']['radius_m']} m, "
            f"v_pref {world['robot']['v_pref_mps']} m/s, Δt {world['dt_s']} s, γ {world['gamma']}, humans by "
            f"{world['human_model']}, robot visible to humans: {world['robot']['visible']}. Learned methods choose "
            "by one-step lookahead (paper eq. 4); `mesa (head)` is MeSA's one-pass policy head."
        ),
        "",
        "## Models",
        "",
        model_table(models),
        "",
    ]
    for r in results:
        s = r.summary
        out += [
            f"## {r.name}",
            "",
            (
                f"{s['spec']['episodes']} episodes per method; run: {s['wall_s']:.0f} s on {s['workers']} "
                f"worker(s), backend {s['backend']}."
            ),
            "",
        ]
        if r.skipped:
            out += [
                f"Not evaluated (no model for this scenario): {', '.join(LABELS.get(n, n) for n in r.skipped)}.",
                "",
            ]
        out += ["Ours:", "", results_table(s["methods"]), ""]
        pub = published_table(r.name, s["methods"])
        out += (
            ["Ours beside the published numbers:", "", pub, ""]
            if pub
            else ["No published numbers printed for this scenario (see Notes).", ""]
        )
        out += ["Failed episodes (seeds):", "", _outcomes(s["methods"]), ""]
    out += [
        "## Statistics",
        "",
        (
            "Per-episode values; Mann-Whitney U (two-sided) with rank-biserial correlation and CLES as in the "
            "paper's Table III; paired tests on identical seeds (Wilcoxon signed-rank, exact McNemar for 0/1 "
            "outcomes) with Holm's correction over all rows of a scenario. Navigation time, path length and "
            "deviation compare successful episodes (paired: seeds both methods solved)."
        ),
        "",
    ]
    labels = {}
    for r in results:
        labels.update({k: v["label"] for k, v in r.summary["methods"].items()})
    for r in results:
        out += [f"### {r.name}", "", stats_table(r.summary["statistics"], labels), ""]
    out += [
        "Published (paper Table III, MeSA vs baselines, as printed): "
        + "; ".join(f"{k}: U {v[0]}, p {v[1]}, RBC {v[2]}, CLES {v[3]}" for k, v in PAPER_TABLE_III.items())
        + ".",
        "",
    ]
    out += [
        "## Figures",
        "",
        f"Trajectories of every method on {panel_scenario} test seed {panel_seed} (paper Fig. 4):",
        "",
        "![trajectories](figures/trajectories.png)",
        "",
        (
            "Paths in the obstacle-free scenario and the spread of their deviation from the straight path "
            "(paper Figs. 2-3):"
        ),
        "",
        "![empty](figures/empty_paths.png)",
        "",
    ]
    if grouped:
        out += [
            "Per-episode deviation from the straight path over the successful test episodes:",
            "",
            "![deviation](figures/deviation_spread.png)",
            "",
        ]
    if curves is not None:
        out += [
            "Learning curves of the shipped models (validation episodes, from their `log.csv`):",
            "",
            "![curves](figures/learning_curves.png)",
            "",
        ]
    elif pngs:
        out += ["Learning curves of the shipped models (their `curves.png`):", ""]
        for p in pngs:
            shutil.copyfile(p, figs / f"curves_{p.parent.name}.png")
            out += [f"![{p.parent.name}](figures/curves_{p.parent.name}.png)", ""]
    else:
        out += ["No learning curves: no model in the models folder ships a `log.csv`.", ""]
    out += [
        "## Notes",
        "",
        (
            "- Published numbers are copied from the MeSA-DRL paper as printed. There, SR + CR + TO exceeds 1 in every "
            "row, so its TO cannot be a share of the same episodes; ours always sum to 1."
        ),
        (
            "- CrowdNav's published SARL (circle-crossing) is not printed: no source available to this project holds "
            "that table, and numbers that cannot be checked against their source are left out."
        ),
        (
            "- AR depends on the reward's constants (docs/reward.md); compare our AR between our rows, not with the "
            "paper's."
        ),
        f"- Table columns: {', '.join(f'{v[0]} = over {v[2]}' for v in SUMMARY_FIELDS.values())}.",
        f"- Per-episode columns saved in `episodes.csv`: {', '.join(EPISODE_COLUMNS)}.",
        "",
    ]
    path = Path(docs) / "benchmark.md"
    path.write_text("\n".join(out))
    return path

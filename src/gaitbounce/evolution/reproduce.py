"""The paper's Fig. 6 experiment: three gait kinds evolved on the six soils, over several seeds.

`reproduce(out_dir)` evolves, with the same budget, the paper's three kinds of gait:

- **efficiency** (circles): maximise distance per energy (Eq. 6 / Eq. 8);
- **disc+distance** (triangles): maximise discriminability (Eq. 5) and distance;
- **discriminability** (stars): maximise Eq. 5 only;

each for every seed of `seeds` (default 0-4) in `out_dir/runs/<kind>/seed-<S>/` (a full
`gaitbounce evolve` output, resumable), evaluates the best gaits on every soil, and tests the
paper's claims across the seeds, paired by seed (the three kinds of one seed share the seed, the
budget and the settings):

- `table.md`: per gait kind the mean +- sample sd over the seeds of f_dB (Eq. 5, rad^2),
  distance per cycle (mm), energy (J), efficiency (mm/J), Eq. 7 (mm^2), and the mean and minimum
  Euclidean distance between the spectra of any two soils within Eq. 1's range for that gait
  (rad); then each claim, whether it holds, and its evidence (paired t-test over the seeds,
  two-sided, and how many seeds show the ordering, values within `TIE_TOLERANCE` counting as
  ties); a claim that rests on the paired test is "untested (one seed)" with a single seed;
- `table.csv`: one row per gait kind and seed, its columns named as the keys of `METRICS` (the
  unit in the name: `discriminability_rad2`, `distance_mm`, ...); `summary.json`: every number
  above under the same keys, the settings and the gaits;
- `fig6_spectra.png` and `bounce_curves.png` for the first seed: its 18 bounce spectra
  (3 gaits x 6 soils, 128 bins each) projected on their first three principal components, and
  the bounce B(t) (Eq. 4) per gait and soil.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats

from gaitbounce import files
from gaitbounce.errors import ConfigError
from gaitbounce.evolution.config import (
    RunConfig,
    load_run_config,
    resumed_config,
    with_overrides,
)
from gaitbounce.evolution.runner import run_evolution, setup_run
from gaitbounce.files import csv_text, json_text, non_finite_as_none, number_text
from gaitbounce.model.evaluator import MODEL_VERSION, Evaluation
from gaitbounce.model.gait import Gait
from gaitbounce.model.robot import Robot

__all__ = [
    "DEFAULT_SEEDS",
    "GAIT_KINDS",
    "METRICS",
    "TIE_TOLERANCE",
    "UNTESTED",
    "ReproduceResult",
    "paired_comparison",
    "pairwise_spectral_distances",
    "paper_claims",
    "reproduce",
]

GAIT_KINDS = (
    ("efficiency", "efficiency", "o"),
    ("disc+distance", "disc+distance", "^"),
    ("discriminability", "discriminability", "*"),
)
"""(label, `--objective`, matplotlib marker) of the paper's three gait kinds (Fig. 6)."""

DEFAULT_SEEDS = (0, 1, 2, 3, 4)
"""Seeds of the experiment: five, so that a paired test across seeds has four degrees of freedom."""

METRICS = (
    ("discriminability_rad2", "f_dB (rad^2)", "{:.3e}"),
    ("distance_mm", "distance (mm/cycle)", "{:.1f}"),
    ("energy_j", "energy (J/cycle)", "{:.2f}"),
    ("efficiency_mm_per_j", "efficiency (mm/J)", "{:.1f}"),
    ("probe_mm2", "Eq. 7 (mm^2)", "{:.0f}"),
    ("mean_pair_rad", "mean pairwise spectral distance (rad)", "{:.4f}"),
    ("min_pair_rad", "min pairwise spectral distance (rad)", "{:.4f}"),
)
"""(key, column title in table.md, format) of the per-gait numbers; the key, unit included, is
the column of table.csv and the key of summary.json's rows."""

SIMULATED_METRICS = (("mujoco_advance_mm", "MuJoCo advance, hard floor (mm/cycle)", "{:.1f}"),)
"""Columns added by `simulate=True`: each best gait played in MuJoCo (docs/physics.md)."""

SIMULATION_SOIL = "hard_floor"
SIMULATION_CYCLES = 2

MOVES_MM = 1.0
"""A gait "moves" when it travels more than this per cycle, mm; below it is a probing gait."""

PROBE_TRAVEL_MM = 10.0
"""A probe's planted tip travels at most this along y per contact phase, mm (sqrt of Eq. 7 for
one phase); the probe preset's is about 5 mm."""

TIE_TOLERANCE = 1e-9
"""Two values of a paired comparison tie when they differ by at most this times max(1, |a|, |b|)
(in the metric's units: rad^2, mm, ...): rounding noise such as +-1e-14 mm between two gaits
that do not move orders nothing."""

OUTPUTS = ("fig6_spectra.png", "bounce_curves.png", "table.md", "table.csv", "summary.json")


@dataclass(frozen=True)
class ReproduceResult:
    """The evolved gaits, their numbers and the claims tested on them.

    Attributes:
        out_dir: the output folder.
        seeds: the seeds, in order.
        gaits: label -> seed -> best gait.
        rows: seed -> label -> {metric key: value, "closest": "soil / soil"}.
        stats: label -> metric key -> {"mean", "sd"} over the seeds (sd with ddof = 1).
        claims: the paper's claims, each {"claim", "holds", "evidence", ...}.
        soil_names: the soils, in Eq. 5 order.
        spectra: (3, T, 128) rad of the first seed, gait kinds in `GAIT_KINDS` order.

    """

    out_dir: Path
    seeds: tuple[int, ...]
    gaits: dict[str, dict[int, Gait]]
    rows: dict[int, dict[str, dict[str, Any]]]
    stats: dict[str, dict[str, dict[str, float]]]
    claims: list[dict[str, Any]]
    soil_names: tuple[str, ...]
    spectra: np.ndarray


def pairwise_spectral_distances(spectra: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Euclidean distances between the spectra of every pair of soils.

    Args:
        spectra: (T, K) one gait's spectra per soil, rad.

    Returns:
        ((T (T-1) / 2,) distances in rad, the (i, j) pairs in the same order).

    """
    f = np.asarray(spectra, dtype=float)
    pairs = list(itertools.combinations(range(len(f)), 2))
    i, j = (np.array(x, dtype=int) for x in zip(*pairs, strict=True))
    return np.linalg.norm(f[i] - f[j], axis=1), pairs


@files.holds_folder_lock("out_dir")
def reproduce(
    out_dir: str | Path,
    base: RunConfig | None = None,
    *,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
    run_figures: bool | None = None,
    log: Callable[[str], None] | None = None,
    simulate: bool = False,
    workers: int = 1,
) -> ReproduceResult:
    """Evolve the three gait kinds for every seed and write the table, claims and figures.

    Args:
        out_dir: output folder.
        base: settings shared by the runs (objective and seed are set per run); default
            `RunConfig()`.
        seeds: the seeds, at least one (the claims' tests need two or more).
        resume: continue the runs in `out_dir/runs/*` (those not there start); `base` may
            differ from their settings in when they stop (`RESUME_CHANGEABLE`: more
            generations extend every run).
        force: overwrite a non-empty `out_dir`'s run files.
        progress: progress bars on stderr.
        figures: write the comparison's PNG figures (Fig. 6 analogue, bounce curves).
        run_figures: write each run's figures too; default: as `figures`.
        log: one-line message sink (e.g. print), or None.
        simulate: also play each best gait in MuJoCo on the hard floor (`SIMULATION_CYCLES`
            cycles, `gaitbounce.physics`) and report its advance beside Eq. 6 (about 1-2 s a
            gait), with the claims it tests.
        workers: processes per run (`run_evolution`); the results do not depend on it.

    Returns:
        The `ReproduceResult`.

    Raises:
        ConfigError: bad settings or seeds, a non-empty folder without resume / force, or a
            run whose settings differ from `base` in more than when it stops.
        RunInterrupted: Ctrl-C during a run (its last finished generation is written).

    """
    out = Path(out_dir)
    say = log or (lambda _m: None)
    base = RunConfig() if base is None else base
    seeds = tuple(seeds)
    if (
        not seeds
        or len(set(seeds)) != len(seeds)
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
    ):
        raise ConfigError(f"seeds must be distinct integers >= 0, at least one; got {seeds!r}")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder")
    if not files.is_empty_folder(out) and not (resume or force):
        raise ConfigError(
            f"output folder {out} is not empty; use --resume to continue or --force to overwrite"
        )
    gaits: dict[str, dict[int, Gait]] = {label: {} for label, _, _ in GAIT_KINDS}
    plan = []
    for seed in seeds:  # every run checked before any runs: a refusal changes no file
        for label, objective, _ in GAIT_KINDS:
            run_dir = out / "runs" / label.replace("+", "_") / f"seed-{seed}"
            config = with_overrides(base, objective=objective, seed=seed)
            again = resume and (run_dir / "config.json").is_file()
            if again:  # the same settings, or more (or fewer) generations
                resumed_config(load_run_config(run_dir), config, run_dir)
            plan.append((seed, label, objective, run_dir, config, again))
    for seed, label, objective, run_dir, config, again in plan:
        say(f"evolving the {label} gait ({objective}, seed {seed}) in {run_dir}")
        result = run_evolution(
            config,
            run_dir,
            resume=again,
            force=force,
            progress=progress,
            figures=figures if run_figures is None else run_figures,
            workers=workers,
        )
        gaits[label][seed] = result.best
    if simulate:
        count = len(seeds) * len(GAIT_KINDS)
        say(f"simulating the {count} best gaits in MuJoCo ({SIMULATION_SOIL}, "
            f"{SIMULATION_CYCLES} cycles)")  # fmt: skip
    return _compare(out, base, seeds, gaits, figures, simulate)


def _compare(
    out: Path,
    base: RunConfig,
    seeds: tuple[int, ...],
    gaits: dict[str, dict[int, Gait]],
    figures: bool,
    simulate: bool = False,
) -> ReproduceResult:
    setup = setup_run(with_overrides(base, objective="discriminability"))
    metrics = METRICS + (SIMULATED_METRICS if simulate else ())
    names = tuple(s.name for s in setup.soils)
    rows: dict[int, dict[str, dict[str, Any]]] = {}
    first: Evaluation | None = None
    for seed in seeds:
        genomes = np.stack([gaits[label][seed].genome for label, _, _ in GAIT_KINDS])
        evaluation = setup.evaluator.evaluate(genomes, keep_intermediates=True)
        first = evaluation if first is None else first
        rows[seed] = {
            label: _row(evaluation, k, names) for k, (label, _, _) in enumerate(GAIT_KINDS)
        }
        if simulate:
            for label, _, _ in GAIT_KINDS:
                rows[seed][label].update(_simulated(setup.robot, gaits[label][seed], base))
    assert first is not None and first.spectra is not None  # at least one seed, intermediates
    stats = {
        label: {key: _mean_sd([rows[seed][label][key] for seed in seeds]) for key, _, _ in metrics}
        for label, _, _ in GAIT_KINDS
    }
    claims = paper_claims(rows, seeds) + (simulated_claims(rows, seeds) if simulate else [])
    _write_tables(out, seeds, rows, stats, claims, metrics)
    files.write_text(
        out / "summary.json",
        json_text(
            non_finite_as_none(
                {
                    "model_version": MODEL_VERSION,
                    "soils": list(names),
                    "seeds": list(seeds),
                    "settings": base.to_dict(),
                    "gaits": {
                        label: {str(seed): gait.to_dict() for seed, gait in by_seed.items()}
                        for label, by_seed in gaits.items()
                    },
                    "rows": {str(seed): row for seed, row in rows.items()},
                    "stats": stats,
                    "claims": claims,
                    "simulation": _simulation_note() if simulate else None,
                }
            )
        ),
    )
    spectra = np.transpose(first.spectra, (1, 0, 2))  # (3, T, 128)
    if figures:
        in_range = (first.invalid_samples == 0).T  # (gaits, soils)
        plot_fig6(spectra, names, out / "fig6_spectra.png", in_range)
        plot_bounce_curves(first, names, out / "bounce_curves.png")
    return ReproduceResult(out, seeds, gaits, rows, stats, claims, names, spectra)


def _row(evaluation: Evaluation, k: int, names: tuple[str, ...]) -> dict[str, Any]:
    """Gait k's numbers; pairwise distances over the soils within Eq. 1's range for it."""
    assert evaluation.spectra is not None
    o = evaluation.objectives
    valid = np.flatnonzero(evaluation.invalid_samples[:, k] == 0)
    row: dict[str, Any] = {
        "discriminability_rad2": float(o["discriminability"][k]),
        "distance_mm": float(o["distance"][k]) * 1e3,
        "energy_j": float(o["energy"][k]),
        "efficiency_mm_per_j": float(o["efficiency"][k]) * 1e3,
        "probe_mm2": float(o["probe"][k]) * 1e6,
        "mean_pair_rad": math.nan,
        "min_pair_rad": math.nan,
        "closest": "",
        "soils_in_range": len(valid),
    }
    if len(valid) >= 2:
        dist, pairs = pairwise_spectral_distances(evaluation.spectra[valid, k])
        i, j = pairs[int(np.argmin(dist))]
        row.update(
            mean_pair_rad=float(np.mean(dist)),
            min_pair_rad=float(np.min(dist)),
            closest=f"{names[valid[i]]} / {names[valid[j]]}",
        )
    return row


def _simulated(robot: Robot, gait: Gait, base: RunConfig) -> dict[str, float]:
    """MuJoCo's advance and pitch RMS for one gait on the hard floor (steady cycles)."""
    from gaitbounce.model.soils import get_soil
    from gaitbounce.physics.report import compare
    from gaitbounce.physics.simulate import SimulationSettings
    from gaitbounce.physics.simulate import simulate as run_simulation

    e = base.evaluator
    settings = SimulationSettings(
        cycles=SIMULATION_CYCLES,
        joint_speed_rad_s=e.joint_speed_rad_s,
        contact=e.contact,
        bounce_model=e.bounce_model,
    )
    steady = compare(run_simulation(robot, gait, get_soil(SIMULATION_SOIL), settings))["steady"]
    return {
        "mujoco_advance_mm": steady["advance_mm"],
        "mujoco_pitch_rms_deg": steady["pitch_rms_deg"],
    }


def _simulation_note() -> dict[str, Any]:
    import mujoco

    from gaitbounce.physics.simulate import SimulationSettings

    return {
        "soil": SIMULATION_SOIL,
        "cycles": SIMULATION_CYCLES,
        "friction": SimulationSettings().friction,
        "mujoco": mujoco.__version__,
    }


def _mean_sd(values: Sequence[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    sd = float(np.std(v, ddof=1)) if len(v) > 1 else math.nan
    return {"mean": float(np.mean(v)), "sd": sd}


def paired_comparison(
    rows: dict[int, dict[str, dict[str, Any]]],
    seeds: tuple[int, ...],
    key: str,
    greater: str,
    lesser: str,
) -> dict[str, Any]:
    """Paired comparison over the seeds of `key`: gait `greater` against gait `lesser`.

    Differences within `TIE_TOLERANCE` count as ties (0) for the ordering and the paired t-test
    (`scipy.stats.ttest_1samp` of the differences, the same as `ttest_rel`); the p-value is NaN
    with fewer than two seeds or when every difference is a tie.
    """
    a = np.array([rows[s][greater][key] for s in seeds], dtype=float)
    b = np.array([rows[s][lesser][key] for s in seeds], dtype=float)
    diff = a - b
    scale = np.maximum(1.0, np.maximum(np.abs(a), np.abs(b)))
    tied = np.abs(diff) <= TIE_TOLERANCE * scale
    diff = np.where(tied, 0.0, diff)
    p = math.nan
    if len(seeds) >= 2 and np.ptp(diff) > 0:
        p = float(scipy.stats.ttest_1samp(diff, 0.0).pvalue)
    elif len(seeds) >= 2 and diff[0] != 0:  # every seed gives the same nonzero difference
        p = 0.0
    return {
        "metric": key,
        "greater": greater,
        "lesser": lesser,
        "mean_difference": float(np.mean(diff)),
        "seeds_in_order": int(np.sum(diff > 0)),
        "seeds_tied": int(np.sum(tied)),
        "seeds": len(seeds),
        "p_value": p,
    }


UNTESTED = "untested (one seed)"
"""A claim's status when it rests on a paired test and the experiment has one seed."""


def _status(test: dict[str, Any] | None, facts: bool = True) -> tuple[bool | None, str]:
    """(holds: True / False / None when untested, status text) of a claim.

    `facts` are the claim's per-seed conditions (True when it has none); `test` its paired
    comparison, which must put every seed in order with p < 0.05, or None.
    """
    if not facts:
        return False, "does not hold"
    if test is None:
        return True, "holds"
    if test["seeds"] < 2:
        return None, UNTESTED
    p = test["p_value"]
    holds = test["seeds_in_order"] == test["seeds"] and not math.isnan(p) and p < 0.05
    return holds, "holds" if holds else "does not hold"


def paper_claims(rows: dict[int, dict[str, dict[str, Any]]], seeds: tuple[int, ...]) -> list[dict]:
    """The paper's claims of section V, each tested across the seeds (see the module docstring).

    Each claim has "status" ("holds", "does not hold", or `UNTESTED` when it needs a paired
    test and there is one seed) and "holds" (True, False or None for untested).
    """
    claims: list[dict[str, Any]] = []
    for greater, lesser, text in (
        (
            "discriminability",
            "efficiency",
            "the discriminability-only gait (stars) spreads the "
            "soils' spectra more than the efficiency gait (circles)",
        ),
        (
            "disc+distance",
            "efficiency",
            "the disc+distance gait (triangles) spreads them more "
            "than the efficiency gait (circles)",
        ),
        (
            "discriminability",
            "disc+distance",
            "the discriminability-only gait spreads them more than the disc+distance gait",
        ),
    ):
        test = paired_comparison(rows, seeds, "discriminability_rad2", greater, lesser)
        holds, status = _status(test)
        claims.append({"claim": text, "holds": holds, "status": status, "test": test})
    distance = [rows[s]["discriminability"]["distance_mm"] for s in seeds]
    probe = [rows[s]["discriminability"]["probe_mm2"] for s in seeds]
    claims.append(
        {
            "claim": "the discriminability-only gait is a probing gait, in the paper's sense: no "
            "forward progress",
            **_facts(bool(np.all(np.abs(distance) <= MOVES_MM))),
            "distance_mm": distance,
        }
    )
    claims.append(
        {
            "claim": "the discriminability-only gait probes in Eq. 7's sense too: its planted "
            f"tip travels at most {PROBE_TRAVEL_MM:g} mm along y per contact phase",
            **_facts(bool(np.all(np.sqrt(probe) <= PROBE_TRAVEL_MM))),
            "probe_mm2": probe,
        }
    )
    for label, text in (
        (
            "efficiency",
            "the gait evolved for efficiency locomotes (the paper: ~130 cm per gait, its robot)",
        ),
        ("disc+distance", "the disc+distance gait locomotes"),
    ):
        test = paired_comparison(rows, seeds, "distance_mm", label, "discriminability")
        moving = [rows[s][label]["distance_mm"] for s in seeds]
        holds, status = _status(test, bool(np.all(np.asarray(moving) > MOVES_MM)))
        claims.append(
            {
                "claim": text,
                "holds": holds,
                "status": status,
                "distance_mm": moving,
                "test": test,
            }
        )
    return claims


def simulated_claims(
    rows: dict[int, dict[str, dict[str, Any]]], seeds: tuple[int, ...]
) -> list[dict[str, Any]]:
    """What MuJoCo's advance on the hard floor says about the locomotion claims."""
    efficiency = [rows[s]["efficiency"]["mujoco_advance_mm"] for s in seeds]
    probing = [rows[s]["discriminability"]["mujoco_advance_mm"] for s in seeds]
    test = paired_comparison(rows, seeds, "mujoco_advance_mm", "efficiency", "discriminability")
    holds, status = _status(test, bool(np.all(np.asarray(efficiency) > MOVES_MM)))
    return [
        {
            "claim": "in MuJoCo too (hard floor) the efficiency gait locomotes, farther than the "
            "discriminability-only gait",
            "holds": holds,
            "status": status,
            "mujoco_advance_mm": efficiency,
            "test": test,
        },
        {
            "claim": "in MuJoCo too (hard floor) the discriminability-only gait stays put",
            **_facts(bool(np.all(np.abs(probing) <= MOVES_MM))),
            "mujoco_advance_mm": probing,
        },
    ]


def _facts(holds: bool) -> dict[str, Any]:
    """The `holds` and `status` entries of a claim checked on every seed, without a test."""
    return {"holds": holds, "status": "holds" if holds else "does not hold"}


def _write_tables(
    out: Path,
    seeds: tuple[int, ...],
    rows: dict[int, dict[str, dict[str, Any]]],
    stats: dict[str, dict[str, dict[str, float]]],
    claims: list[dict[str, Any]],
    metrics: tuple[tuple[str, str, str], ...] = METRICS,
) -> None:
    header = ["gait", "seed", *(key for key, _, _ in metrics), "closest_soils"]
    cells = [
        [
            label,
            str(seed),
            *(fmt.format(rows[seed][label][key]) for key, _, fmt in metrics),
            rows[seed][label]["closest"],
        ]
        for label, _, _ in GAIT_KINDS
        for seed in seeds
    ]
    files.write_text(out / "table.csv", csv_text(header, cells))
    titles = ["gait", *(title for _, title, _ in metrics)]
    lines = [
        f"Mean +- sample sd over {len(seeds)} seeds ({', '.join(map(str, seeds))}); "
        "pairwise spectral distances over the soils within Eq. 1's range for each gait.",
        "",
        "| " + " | ".join(titles) + " |",
        "|" + "|".join("---" for _ in titles) + "|",
    ]
    for label, _, _ in GAIT_KINDS:
        cells_md = [_plus_minus(stats[label][key], fmt) for key, _, fmt in metrics]
        lines.append("| " + " | ".join([label, *cells_md]) + " |")
    lines += ["", "The paper's claims (section V), tested across the seeds:", ""]
    for claim in claims:
        lines.append(f"- {claim['status']}: {claim['claim']}; {_evidence(claim)}")
    files.write_text(out / "table.md", "\n".join(lines) + "\n")


def _plus_minus(stat: dict[str, float], fmt: str) -> str:
    if math.isnan(stat["sd"]):
        return number_text(fmt, stat["mean"])
    return f"{number_text(fmt, stat['mean'])} ± {number_text(fmt, stat['sd'])}"


def _evidence(claim: dict[str, Any]) -> str:
    parts = []
    test = claim.get("test")
    if test is not None:
        p = test["p_value"]
        if test["seeds"] < 2:
            p_text = "no paired t-test (it needs two or more seeds)"
        else:
            p_text = "paired t-test p = " + (
                "n/a (every seed ties)" if math.isnan(p) else f"{p:.2g}"
            )
        ties = (
            f" ({test['seeds_tied']} tied within {TIE_TOLERANCE:g})" if test["seeds_tied"] else ""
        )
        parts.append(
            f"{test['metric']} {test['greater']} - {test['lesser']}: mean difference "
            f"{test['mean_difference']:.3g}, in order on {test['seeds_in_order']} of "
            f"{test['seeds']} seeds{ties}, {p_text}"
        )
    if "distance_mm" in claim:
        d = ", ".join(number_text("{:.1f}", v) for v in claim["distance_mm"])
        parts.append(f"distance per cycle (mm) by seed: {d}")
    if "mujoco_advance_mm" in claim:
        d = ", ".join(number_text("{:.1f}", v) for v in claim["mujoco_advance_mm"])
        parts.append(f"MuJoCo advance per cycle (mm) by seed: {d}")
    if "probe_mm2" in claim:
        t = ", ".join(f"{math.sqrt(v):.0f}" for v in claim["probe_mm2"])
        parts.append(f"sqrt(Eq. 7) (mm) by seed: {t}")
    return "; ".join(parts)


def pca_3(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, K) points on their first three principal components.

    Returns:
        ((N, 3) scores, (3,) share of the variance each component explains). The sign of each
        component is fixed so that its largest loading is positive (deterministic output).

    """
    x = np.asarray(points, dtype=float)
    centred = x - x.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    vt = vt[:3]
    sign = np.sign(vt[np.arange(len(vt)), np.argmax(np.abs(vt), axis=1)])
    vt = vt * sign[:, None]
    var = s**2
    share = var[:3] / var.sum() if var.sum() > 0 else np.zeros(3)
    scores = centred @ vt.T
    if scores.shape[1] < 3:
        scores = np.pad(scores, ((0, 0), (0, 3 - scores.shape[1])))
        share = np.pad(share, (0, 3 - len(share)))
    return scores, share


def plot_fig6(
    spectra: np.ndarray,
    soil_names: tuple[str, ...],
    path: str | Path,
    in_range: np.ndarray | None = None,
) -> Path:
    """Fig. 6 analogue: spectra of each gait on each soil in a 3-D PCA projection.

    Args:
        spectra: (G, T, K) rad, gait kinds in `GAIT_KINDS` order.
        soil_names: T soil names.
        path: PNG to write.
        in_range: optional (G, T) bool, False where the gait sinks beyond Eq. 1's range on the
            soil: drawn hollow (such pairs add nothing to Eq. 5).

    Returns:
        The written path.

    """
    from gaitbounce.plots import pyplot, save_figure

    g, t, k = spectra.shape
    scores, share = pca_3(spectra.reshape(g * t, k))
    scores = scores.reshape(g, t, 3)
    plt = pyplot()
    fig = plt.figure(figsize=(11, 5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    colours = plt.get_cmap("tab10")
    valid = np.ones((g, t), dtype=bool) if in_range is None else np.asarray(in_range, bool)
    for gi, (_, _, marker) in enumerate(GAIT_KINDS[:g]):
        for ti in range(t):
            x, y, z = scores[gi, ti]
            size = 140 if marker == "*" else 60
            style = {"color": colours(ti)}
            if not valid[gi, ti]:
                style = {"facecolors": "none", "edgecolors": colours(ti)}
            ax3.scatter([x], [y], [z], marker=marker, s=size, **style)
            ax2.scatter([x], [y], marker=marker, s=size, **style)
        ax2.plot(scores[gi, :, 0], scores[gi, :, 1], color="0.7", lw=0.8, zorder=0)
    for ti, name in enumerate(soil_names):
        ax2.scatter([], [], marker="s", color=colours(ti), label=name)
    for label, _, marker in GAIT_KINDS[:g]:
        ax2.scatter([], [], marker=marker, color="k", label=f"{label} gait")
    for ax in (ax3, ax2):  # projections of spectra in rad on unit vectors: rad
        ax.set_xlabel(f"PC1 (rad; {share[0]:.0%} of the variance)")
        ax.set_ylabel(f"PC2 (rad; {share[1]:.0%})")
    ax3.set_zlabel(f"PC3 (rad; {share[2]:.0%})")
    ax3.set_title("Bounce spectra, 3-D PCA (Fig. 6 analogue)")
    title = "PC1 vs PC2 (grey line: soils in Eq. 5 order"
    ax2.set_title(title + ("; hollow: beyond Eq. 1's range)" if not valid.all() else ")"))
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize="x-small", loc="best")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_bounce_curves(evaluation, soil_names: tuple[str, ...], path: str | Path) -> Path:
    """Bounce B(t) (Eq. 4), one panel per gait kind, one line per soil."""
    from gaitbounce.plots import pyplot, save_figure

    traj = evaluation.trajectory
    plt = pyplot()
    n = len(evaluation.genomes)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.8), sharey=True, squeeze=False)
    for gi, ax in enumerate(axes[0]):
        m = int(traj.lengths[gi])
        for ti, name in enumerate(soil_names):
            ax.plot(traj.time_s[gi, :m], np.degrees(evaluation.bounce[ti, gi, :m]), label=name)
        ax.set_title(f"{GAIT_KINDS[gi][0]} gait")
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("gait bounce B (deg)")
    axes[0, -1].legend(fontsize="x-small")
    fig.tight_layout()
    return save_figure(fig, path)

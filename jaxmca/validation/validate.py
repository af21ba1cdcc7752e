"""Compare MCAs on drives through the same platform model: the paper's tables and plots.

    python -m jaxmca.validate --mca drl,cw,zero --out reports/validation            # the 15 validation drives + comma2k19
    python -m jaxmca.validate --mca drl,cw --policy runs/x/policy.npz --data my_drive.csv --out runs/x/report
    python -m jaxmca.validate --data ../shared/data/foreign --out runs/foreign     # a folder of CSV logs

MCAs: ``drl`` (the policy file, ``--policy``, default the shipped one), ``cw`` (the classical washout
with the shipped parameters SHGO-tuned on J, or ``--cw-params FILE``), ``cw_felt`` (the same washout
SHGO-tuned on the perception score, or ``--cw-felt-params FILE``), the NMPC (``jaxmca.baselines.nmpc``: the
real-time iteration, or ``--nmpc-solver ipopt``; drives in ``--workers`` processes, results cached per
drive, configuration and code) as ``nmpc`` (the cockpit envelope as constraints, the current reference
held over the horizon as a live simulator knows it, its cost on what the driver perceives (the vestibular
model as NMPC states), weights tuned on the perception score: ``baselines/nmpc_felt.json``), ``nmpc_full``
(the same knowing each drive's future over its horizon: an offline bound), ``nmpc_physical`` (envelope,
hold, the cost on the physical cues only, tuned on the perception score: ``baselines/nmpc_felt_physical.json``),
``nmpc_j`` (envelope, hold, physical cost, weights tuned on J: ``baselines/nmpc_j.json``) and
``nmpc_free`` (the paper's: joint limits only, the future known, the default weights), and ``zero``
(the platform held still). With ``--replies`` (one replies CSV of ``python -m jaxmca.serve.replay``
per drive) what an MCA server sent back is scored too, as ``replies``: its joint commands played through
the platform model, timed by the server's own compute times.
Every MCA is scored on J and on the perception score (``metrics.perception``: 0 a perfect match, 1 no
better than holding still), with its false-cue part, the amplitude, the largest tilt and head excursion.
Every MCA runs step by step through its real-time NumPy code from rest, and its commands through the
platform model; each step is timed. Writes ``report.md`` and ``report.json``: J per drive and MCA with
means; per-axis RMSE, PCC and amplitude ratio (the least-squares gain of felt on reference cue: PCC is
blind to scale); the perception score per drive and per channel and the false cues per channel; the
Wilcoxon signed-rank test of DRL against each other MCA on J and on the perception score; the compute
time per 12 ms step; PNGs per drive (cues of every MCA against the reference; head position and
orientation; joints against their limits) and ``felt_f_xy.png`` (f_x, f_y of every MCA on one braking
and one slalom drive). With ``--supervisor`` every
MCA runs with the supervisor (``jaxmca.deploy.supervisor``), and the steps it took are counted.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

from jaxmca import envelope, kinematics, metrics, tools
from jaxmca.baselines import tune_nmpc, tune_washout
from jaxmca.baselines.nmpc import SOLVERS, NMPCConfig
from jaxmca.baselines.washout import WashoutMCA
from jaxmca.baselines.zero_motion import ZeroMotionMCA
from jaxmca.constants import DT_S
from jaxmca.deploy import PolicyFileError, Supervisor, run_loop
from jaxmca.files import provenance, write_json, write_text
from jaxmca.policies import SHIPPED_POLICY
from jaxmca.reference.cuelog import CUE_COLUMNS, LogError, read_csv, resample
from jaxmca.reference.datasets import real_drive, simulate_split
from jaxmca.reference.preprocessing import ReferencePreprocessing
from jaxmca.shaped_mca import load_mca
from jaxmca.so3 import euler_zyx
from jaxmca.validation.evaluate import VARIANT_LABELS
from jaxmca.validation.nmpc_runs import NMPCRunner, default_cache_dir
from jaxmca.validation.replies import CommandPlayback

MCA_NAMES = {"drl": "DRL", "cw": "CW (J-tuned)", "cw_felt": "CW (perception-tuned)", "nmpc": "NMPC (envelope, hold)",
             "nmpc_full": "NMPC (envelope, full preview)", "nmpc_physical": "NMPC (envelope, hold, physical cost)",
             "nmpc_j": "NMPC (envelope, hold, J-tuned)", "nmpc_free": "NMPC (no envelope, full preview)",
             "zero": "zero motion", "replies": "server replies"}
CHOICES = ("drl", "cw", "cw_felt", "nmpc", "nmpc_full", "nmpc_physical", "nmpc_j", "nmpc_free", "zero")


def nmpc_settings(name: str) -> NMPCConfig:
    """The NMPC of each ``nmpc*`` name of ``CHOICES`` (see the module note)."""
    if name == "nmpc":
        return tune_nmpc.load_tuned(tune_nmpc.TUNED_FELT)
    if name == "nmpc_full":
        return tune_nmpc.load_tuned(tune_nmpc.TUNED_FELT).replace(preview="full")
    if name == "nmpc_physical":
        return tune_nmpc.load_tuned(tune_nmpc.TUNED_FELT_PHYSICAL)
    if name == "nmpc_j":
        return tune_nmpc.load_tuned(tune_nmpc.TUNED_J)
    if name == "nmpc_free":
        return NMPCConfig()
    raise ValueError(f"{name!r} is not an NMPC of {', '.join(CHOICES)}")


def load_drives(sources: list[str], preprocessing: ReferencePreprocessing, seed: int = 0):
    """Drives from ``validation`` (the generated validation split, plus the real comma2k19 minute),
    ``bank`` (the generated robustness bank), a folder of CSV logs or CSV files, on the 12 ms grid and
    pre-processed."""
    logs = []
    for source in sources:
        if source == "validation":
            logs += [preprocessing.apply(log) for log in simulate_split("validation", seed)] + [real_drive(preprocessing)]
        elif source == "bank":
            logs += [preprocessing.apply(log) for log in simulate_split("bank", seed)]
        elif os.path.isdir(source):
            names = sorted(n for n in os.listdir(source) if n.endswith(".csv"))
            if not names:
                raise LogError(f"{source}: no .csv files")
            logs += [preprocessing.apply(resample(read_csv(os.path.join(source, n)))) for n in names]
        else:
            logs.append(preprocessing.apply(resample(read_csv(source))))
    return logs


def make_mcas(names: list[str], robot, config, policy: str | None, cw_params: str | None, nmpc: NMPCRunner | None = None,
              cw_felt_params: str | None = None) -> dict:
    """The MCAs by name; with ``drl`` the baselines run on the policy file's robot and platform config.
    ``nmpc``: how to run the NMPCs (solver, cache, workers; its settings give way to each name's,
    ``nmpc_settings``; default: the RTI, one worker, no cache)."""
    unknown = [n for n in names if n not in CHOICES]
    if unknown or not names:
        raise ValueError(f"--mca {','.join(names)}: choose from {', '.join(CHOICES)}")
    mcas = {}
    if "drl" in names:
        drl = load_mca(policy or SHIPPED_POLICY)
        robot, config = drl.robot, drl.config
    for name in names:
        if name == "drl":
            mcas[name] = drl
        elif name == "cw":
            mcas[name] = WashoutMCA(tune_washout.load_tuned(cw_params or tune_washout.TUNED), robot, config)
        elif name == "cw_felt":
            mcas[name] = WashoutMCA(tune_washout.load_tuned(cw_felt_params or tune_washout.TUNED_FELT), robot, config)
        elif name.startswith("nmpc"):
            mcas[name] = dataclasses.replace(nmpc or NMPCRunner(robot, config), robot=robot, config=config, settings=nmpc_settings(name))
        else:
            mcas[name] = ZeroMotionMCA(robot, config)
    return mcas


def replies_mcas(paths: list[str], logs, robot, config) -> list:
    """One ``CommandPlayback`` per drive from its replies file; ``ValueError`` naming the file when the
    count of files or of steps does not match the drives."""
    if len(paths) != len(logs):
        raise ValueError(f"--replies: {len(paths)} file(s) for {len(logs)} drive(s); give one per drive, in order")
    playbacks = []
    for path, log in zip(paths, logs):
        playback = CommandPlayback.from_replies(robot, config, path)
        if len(playback.q_commands) != len(log):
            raise ValueError(f"{path}: {len(playback.q_commands)} replies for the {len(log)} steps of {log.name}")
        playbacks.append(playback)
    return playbacks


def validate(mcas: dict, logs, out_dir: str | None = None, progress: bool = True) -> dict:
    """Run every MCA over every drive; returns the report (also written, with PNGs, to ``out_dir``).

    An MCA may be a list with one MCA per drive (``CommandPlayback`` of each drive's replies); one
    with ``compute_ms`` (the server's own times) is timed by those, not by its playback."""
    from tqdm import tqdm

    rows, timing = [], {name: [] for name in mcas}
    shown, picked = [], showcase([log.name for log in logs])
    with tqdm(total=len(logs) * len(mcas), desc="drives x MCAs", disable=not progress) as bar:
        solved = {}  # the NMPC's runs, all drives at once (workers, cache)
        for name, mca in mcas.items():
            if isinstance(mca, NMPCRunner):
                bar.set_postfix(mca=name)
                solved[name] = mca.run(logs, bar.update)
        for log in logs:
            row = {"drive": log.name, "mca": {}}
            runs = {}
            for name, mca in mcas.items():
                mca = mca[len(rows)] if isinstance(mca, list) else mca
                bar.set_postfix(drive=log.name, mca=name)
                if name in solved:
                    report, solves = solved[name][len(rows)]
                else:
                    report, solves = run_loop(mca, log.f_m_s2, log.omega_rad_s), None
                    bar.update()
                runs[name] = report
                timing[name].append(report.step_ms if getattr(mca, "compute_ms", None) is None else mca.compute_ms[~np.isnan(mca.compute_ms)])
                row["mca"][name] = metrics.cue_scores(log.cues, report.felt) | envelope.run_check(mca.robot, report.q_rad, report.felt) | {"supervised_steps": int(report.supervised.sum())}
                if isinstance(mca, CommandPlayback):
                    row["mca"][name]["lost_replies"] = mca.lost
                if solves is not None:
                    row["mca"][name]["solves"] = solves
            rows.append(row)
            if out_dir is not None:
                plot_drive(log, runs, mca.robot, out_dir)
                if len(rows) - 1 in picked:
                    shown.append((log, runs))
    result = {"rows": rows, "mcas": list(mcas), "summary": summarise(rows, list(mcas)), "timing_ms": timing_table(timing)}
    if "drl" in mcas:
        result["drl_variant"] = mcas["drl"].policy.variant
    nmpcs = {name: mca.settings.to_dict() | {"solver": mca.solver} for name, mca in mcas.items() if isinstance(mca, NMPCRunner)}
    if nmpcs:
        result["nmpc_settings"] = nmpcs
    if out_dir is not None:
        plot_felt_forces(shown, os.path.join(out_dir, "felt_f_xy.png"))
        result["provenance"] = provenance()
        write_json(os.path.join(out_dir, "report.json"), result)
        write_text(os.path.join(out_dir, "report.md"), markdown(result))
    return result


def wilcoxon_against(values: dict, reference: str) -> dict:
    """For each other MCA: the drives on which ``reference`` is lower (better), and the two-sided Wilcoxon
    signed-rank p-value of the paired per-drive values (NaN when fewer than two drives or all equal)."""
    from scipy.stats import wilcoxon

    out = {}
    for other in (n for n in values if n != reference):
        a, b = values[reference], values[other]
        p = float(wilcoxon(a, b).pvalue) if len(a) >= 2 and np.any(a != b) else float("nan")
        out[other] = {"wins": int(np.sum(a < b)), "drives": len(a), "p_value": p}
    return out


PER_CHANNEL = ("rmse", "pcc", "amplitude", "perceived_error_channels", "false_cues")
PER_DRIVE = ("tilt_rate_excess_deg_s", "tilt_max_deg", "head_excursion_max_m")


def summarise(rows, names) -> dict:
    per = lambda key: {n: np.array([r["mca"][n][key] for r in rows]) for n in names}  # noqa: E731
    j, felt = per("J"), per("perceived_error")
    out = {"mean_J": {n: float(j[n].mean()) for n in names}, "mean_perceived_error": {n: float(felt[n].mean()) for n in names},
           "envelope_exit_drives": {n: int(np.sum(per("envelope_exits")[n] > 0)) for n in names}}
    for key in PER_CHANNEL:
        out[f"mean_{key}"] = {n: v.mean(axis=0).tolist() for n, v in per(key).items()}
    out["max_false_cues"] = {n: v.max(axis=0).tolist() for n, v in per("false_cues").items()}
    for key in PER_DRIVE:
        out[f"mean_{key}"] = {n: float(v.mean()) for n, v in per(key).items()}
        out[f"max_{key}"] = {n: float(v.max()) for n, v in per(key).items()}
    out["wilcoxon"] = wilcoxon_against(j, "drl") if "drl" in names else {}
    out["wilcoxon_perceived"] = wilcoxon_against(felt, "drl") if "drl" in names else {}
    return out


def timing_table(timing) -> dict:
    out = {}
    for name, chunks in timing.items():
        t = np.concatenate(chunks)
        out[name] = {"mean": float(t.mean()), "std": float(t.std()), "p99": float(np.percentile(t, 99)), "steps": int(t.size)}
    return out


def _per_drive_table(names, rows, labels, key, mean) -> list[str]:
    head = " | ".join(labels[n] for n in names)
    lines = [f"| drive | {head} |", "|---" * (len(names) + 1) + "|"]
    for r in rows:
        best = min(names, key=lambda n: r["mca"][n][key])
        cells = [f"**{r['mca'][n][key]:.3f}**" if n == best else f"{r['mca'][n][key]:.3f}" for n in names]
        lines.append(f"| {r['drive']} | " + " | ".join(cells) + " |")
    return lines + ["| **mean** | " + " | ".join(f"{mean[n]:.3f}" for n in names) + " |"]


def markdown(result) -> str:
    names, rows, s = result["mcas"], result["rows"], result["summary"]
    variant = result.get("drl_variant", "pure")
    labels = MCA_NAMES | ({} if variant == "pure" else {"drl": f"DRL: {VARIANT_LABELS[variant]}"})
    head = " | ".join(labels[n] for n in names)
    lines = ["# Validation report", ""]
    if "provenance" in result:
        p = result["provenance"]
        lines += [f"{p['date']}, git {p['git_revision']}, {p['machine']}.", ""]
    lines += ["Every MCA runs from rest through the same platform model (IK, joint limits, FK). The classical washouts",
              "use the shipped SHGO-tuned parameters (on J; on the perception score). J: the paper's objective (lower is",
              "better, -6 perfect). Perception score: 0 a perfect match, 1 no better than holding still, above 1 worse.", "",
              "## Summary (mean over the drives)", "",
              "| MCA | J | perception score | f_x / f_y amplitude | largest false cue (threshold units) | tilt rate above threshold (deg/s) "
              "| largest tilt (deg) | largest head excursion (m) | drives leaving the envelope |", "|---|---|---|---|---|---|---|---|---|"]
    for n in names:
        amp = s["mean_amplitude"][n]
        lines.append(f"| {labels[n]} | {s['mean_J'][n]:.3f} | {s['mean_perceived_error'][n]:.3f} | {amp[0]:.2f} / {amp[1]:.2f} | "
                     f"{max(s['max_false_cues'][n]):.2f} | {s['mean_tilt_rate_excess_deg_s'][n]:.2f} | {s['max_tilt_max_deg'][n]:.1f} | "
                     f"{s['max_head_excursion_max_m'][n]:.2f} | {s['envelope_exit_drives'][n]} of {len(rows)} |")
    lines += ["", "## Objective J per drive", ""] + _per_drive_table(names, rows, labels, "J", s["mean_J"])
    lines += ["", "## Perception score per drive", ""] + _per_drive_table(names, rows, labels, "perceived_error", s["mean_perceived_error"])
    if s["wilcoxon"]:
        lines += ["", "## DRL against the other MCAs (Wilcoxon signed-rank test, two-sided)", "",
                  "| against | DRL better on J | p-value (J) | DRL better on the perception score | p-value (perception) |", "|---|---|---|---|---|"]
        for other, w in s["wilcoxon"].items():
            wp = s["wilcoxon_perceived"][other]
            lines.append(f"| {labels[other]} | {w['wins']} of {w['drives']} | {w['p_value']:.3g} | {wp['wins']} of {wp['drives']} | {wp['p_value']:.3g} |")
    lines += ["", "## Cockpit envelope (`jaxmca.envelope`, defaults): steps outside / smallest relative margin / steps the supervisor took", "",
              f"| drive | {head} |", "|---" * (len(names) + 1) + "|"]
    for r in rows:
        lines.append(f"| {r['drive']} | " + " | ".join(
            f"{r['mca'][n]['envelope_exits']} / {r['mca'][n]['envelope_margin_min']:.2f} / {r['mca'][n]['supervised_steps']}" for n in names) + " |")
    lines += ["", "## Per axis, mean over the drives: RMSE (m/s^2, deg/s) / PCC / amplitude ratio", "",
              "| MCA | " + " | ".join(CUE_COLUMNS) + " |", "|---" * 7 + "|"]
    for n in names:
        cells = [f"{e:.2f} / {c:.2f} / {a:.2f}" for e, c, a in zip(s["mean_rmse"][n], s["mean_pcc"][n], s["mean_amplitude"][n])]
        lines.append(f"| {labels[n]} | " + " | ".join(cells) + " |")
    lines += ["", "## Per axis, perceived: error above threshold (threshold units RMS, mean over the drives) / false cues (mean / worst drive)", "",
              "| MCA | " + " | ".join(CUE_COLUMNS) + " |", "|---" * 7 + "|"]
    for n in names:
        cells = [f"{e:.2f} / {f:.2f} / {w:.2f}" for e, f, w in zip(s["mean_perceived_error_channels"][n], s["mean_false_cues"][n], s["max_false_cues"][n])]
        lines.append(f"| {labels[n]} | " + " | ".join(cells) + " |")
    lines += ["", "## Compute time per 12 ms step (ms, this machine, one NumPy step each)", "", "| MCA | mean | std | p99 |", "|---|---|---|---|"]
    for n, t in result["timing_ms"].items():
        lines.append(f"| {labels[n]} | {t['mean']:.3f} | {t['std']:.3f} | {t['p99']:.3f} |")
    solved = [n for n in names if "solves" in rows[0]["mca"][n]]
    knows = {"full": "it knows the future reference over its horizon: a prerecorded drive; the DRL does not",
             "hold": "it holds the current reference over its horizon, as the DRL knows it"}
    for n in solved:
        settings = result.get("nmpc_settings", {}).get(n, {})
        what = [knows[settings["preview"]]] if "preview" in settings else []
        what += [f"{settings['horizon_stages']} stages of {settings['stage_steps'] * DT_S * 1e3:.0f} ms"] if "horizon_stages" in settings else []
        what += (["the cockpit envelope as constraints"] if settings.get("envelope") else ["joint limits only, no envelope"]) if settings else []
        lines += ["", f"## {labels[n]} solves" + (f" ({'; '.join(what)})" if what else ""), "",
                  "| drive | solves | failed | fallback: plan / brake | solve ms mean / p99 / max |", "|---|---|---|---|---|"]
        for r in rows:
            v = r["mca"][n]["solves"]
            lines.append(f"| {r['drive']} | {v['solves']} | {v['failed']} | {v['fallback_plan']} / {v['fallback_brake']} | "
                         f"{v['ms_mean']:.1f} / {v['ms_p99']:.1f} / {v['ms_max']:.1f} |")
    lines += ["", "Perception score (`jaxmca.metrics.perception`): reference and felt cues through the Telban/Cardullo otolith and",
              "semicircular-canal models (`jaxmca.vestibular`); their difference counted only above Benson's thresholds",
              "(0.063, 0.057, 0.154 m/s^2; 2.04, 2.07, 1.5 deg/s), in threshold units; RMS over time and channels; divided by the",
              "same for holding still. False cues: the error above threshold where the reference is below it. Tilt rate above",
              "threshold: the roll and pitch rate error above 2.04 / 2.07 deg/s where the car does not roll or pitch perceptibly.",
              "Amplitude ratio: least-squares gain of felt on reference (1 full scale, 0 no motion).", "",
              "Plots: `felt_f_xy.png` (f_x, f_y of every MCA on one braking and one slalom drive); per drive",
              "`<drive>_cues.png`, `<drive>_head.png`, `<drive>_joints.png`."]
    return "\n".join(lines) + "\n"


def plot_felt_forces(drives: list, out_path: str) -> None:
    """One PNG: reference and felt f_x and f_y of every MCA on each of ``drives`` ((log, runs) pairs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(drives), figsize=(7 * len(drives), 6), sharex="col", squeeze=False)
    for col, (log, runs) in enumerate(drives):
        for row, channel in enumerate((0, 1)):
            ax = axes[row, col]
            ax.plot(log.time_s, log.cues[:, channel], color="0.55", lw=1.8, label="reference")
            for name, report in runs.items():
                ax.plot(log.time_s, report.felt[:, channel], lw=1.0, label=MCA_NAMES[name])
            ax.set_ylabel(f"{CUE_COLUMNS[channel]} (m/s^2)")
            ax.grid(alpha=0.3)
        axes[0, col].set_title(log.name)
        axes[-1, col].set_xlabel("t (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(out_path) or ".", exist_ok=True)
    fig.savefig(out_path, dpi=90)
    plt.close(fig)


def showcase(names: list[str]) -> list[int]:
    """Indices of the drives ``felt_f_xy.png`` shows: the first braking and the first slalom drive by name
    (``brak``, ``slalom``), else the first one or two drives."""
    picks = [next((i for i, n in enumerate(names) if word in n.lower()), None) for word in ("brak", "slalom")]
    picks = [i for i in picks if i is not None]
    return picks or list(range(min(2, len(names))))


def plot_drive(log, runs: dict, robot, out_dir: str) -> None:
    """Three PNGs: the cues of every MCA against the reference, head position and orientation, joints."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stem = os.path.join(out_dir, os.path.splitext(log.name)[0])
    os.makedirs(out_dir, exist_ok=True)
    t = log.time_s
    deg = 180.0 / np.pi
    fig, axes = plt.subplots(6, 1, figsize=(11, 12), sharex=True)
    for i, ax in enumerate(axes):
        scale = 1.0 if i < 3 else deg
        ax.plot(t, log.cues[:, i] * scale, color="0.55", lw=1.6, label="reference")
        for name, report in runs.items():
            ax.plot(t, report.felt[:, i] * scale, lw=0.9, label=MCA_NAMES[name])
        ax.set_ylabel(f"{CUE_COLUMNS[i]} ({'m/s^2' if i < 3 else 'deg/s'})")
        ax.grid(alpha=0.3)
    columns = 3  # below the panels: a row of every MCA's name would be wider than the figure and squeeze the panels
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", fontsize=8, ncol=columns)
    axes[0].set_title(f"{log.name}: felt against reference cues")
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout(rect=(0.0, 0.018 * -(-(len(runs) + 1) // columns) + 0.005, 1.0, 1.0))
    fig.savefig(stem + "_cues.png", dpi=90)
    plt.close(fig)

    fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
    for name, report in runs.items():
        pos, rot = kinematics.head_pose(robot, report.q_rad)
        pos0, _ = kinematics.head_pose(robot, robot.q_neutral_rad)
        euler = euler_zyx(rot, np) * deg
        for i in range(3):
            axes[0, i].plot(t, pos[:, i] - pos0[i], lw=0.9, label=MCA_NAMES[name])
            axes[1, i].plot(t, euler[:, i], lw=0.9, label=MCA_NAMES[name])
    for i, axis in enumerate("xyz"):
        axes[0, i].set_title(f"head {axis} from neutral (m)")
        axes[1, i].set_title(f"{('roll', 'pitch', 'yaw')[i]} (deg)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(stem + "_head.png", dpi=90)
    plt.close(fig)

    lim = robot.limits
    fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
    for j, ax in enumerate(axes.flat):
        for name, report in runs.items():
            ax.plot(t, report.q_rad[:, j] * deg, lw=0.9, label=MCA_NAMES[name])
        for bound in (lim.q_min_rad[j], lim.q_max_rad[j]):
            ax.axhline(bound * deg, color="r", lw=0.8, ls="--")
        ax.set_title(f"A{j + 1} (deg)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(stem + "_joints.png", dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.validate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.validate"))
    parser.add_argument("--mca", default="drl,cw,zero", help=f"comma-separated: {', '.join(CHOICES)} (default drl,cw,zero)")
    parser.add_argument("--policy", default=None, help="policy file for drl (default: policies/kr500.npz)")
    parser.add_argument("--cw-params", default=None, help="tuned-washout JSON for cw (default: the shipped J-tuned one)")
    parser.add_argument("--cw-felt-params", default=None, help="tuned-washout JSON for cw_felt (default: the shipped perception-tuned one)")
    parser.add_argument("--data", nargs="+", default=["validation"], help="'validation', 'bank' (the robustness bank), folders of CSV logs, or CSV files")
    parser.add_argument("--supervisor", action="store_true", help="every MCA with the supervisor (jaxmca.deploy.supervisor); default off: the MCAs alone")
    parser.add_argument("--replies", nargs="+", default=None,
                        help="replies CSVs of python -m jaxmca.serve.replay, one per drive of --data in order: scored as the MCA 'replies'")
    parser.add_argument("--nmpc-horizon", type=int, default=None, help="NMPC stages, for every NMPC (default: each one's own; 50 or 60)")
    parser.add_argument("--nmpc-stage-steps", type=int, default=None, help="12 ms steps per NMPC stage, for every NMPC (default: each one's own, 4: 48 ms)")
    parser.add_argument("--nmpc-solver", choices=SOLVERS, default="rti", help="rti (real-time iteration, default) or ipopt (to convergence)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes for the NMPC drives (default: the cores)")
    parser.add_argument("--cache", default=default_cache_dir(), help="NMPC results per (drive, config, code) (default ~/.cache/jaxmca/nmpc)")
    parser.add_argument("--no-cache", action="store_true", help="solve the NMPC drives again, store nothing")
    parser.add_argument("--out", required=True, help="folder for report.md, report.json and the PNGs")
    args = parser.parse_args(argv)
    from jaxmca.platform import PlatformConfig
    from jaxmca.robot import kr500

    names = [n.strip() for n in args.mca.split(",") if n.strip()]
    try:
        runner = NMPCRunner(kr500(), PlatformConfig(), NMPCConfig(), args.nmpc_solver, None if args.no_cache else args.cache, max(args.workers, 1))
        mcas = make_mcas(names, kr500(), PlatformConfig(), args.policy, args.cw_params, runner, args.cw_felt_params)
        overrides = {k: v for k, v in (("horizon_stages", args.nmpc_horizon), ("stage_steps", args.nmpc_stage_steps)) if v is not None}
        for name, mca in mcas.items():
            if isinstance(mca, NMPCRunner) and overrides:
                mcas[name] = dataclasses.replace(mca, settings=mca.settings.replace(**overrides))
        prep = mcas["drl"].preprocessing if "drl" in mcas else ReferencePreprocessing()
        if args.supervisor:
            for mca in mcas.values():
                mca.supervisor = Supervisor(mca.robot, mca.config)
        logs = load_drives(args.data, prep)
        if args.replies is not None:
            mcas["replies"] = replies_mcas(args.replies, logs, kr500(), PlatformConfig())
    except (PolicyFileError, LogError, ValueError) as e:
        parser.error(str(e))
    result = validate(mcas, logs, args.out)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

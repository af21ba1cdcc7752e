"""The README's headline, NMPC-frontier and timing tables and the model card's per-set table, read from the committed reports.

    python scripts/report_tables.py           # print both tables
    python scripts/report_tables.py --write   # put them between their markers in README.md, docs/baselines.md, the model card
    python scripts/report_tables.py --check   # exit 1 if either file disagrees with the reports (a test runs this)

Sources: ``reports/validation/report.json`` (``python -m jaxmca.validate --out reports/validation``),
``reports/shaped/`` (the same for the shipped shaped-washout policy: ``validation`` and ``foreign`` from
``python -m jaxmca.validate --mca drl,cw_felt,zero --policy policies/kr500_shaped.npz [--data ../shared/data/foreign]``,
``evaluation/supervisor_off.json`` from ``python -m jaxmca.evaluate policies/kr500_shaped.npz --bank``,
``washout_alone/validation`` and ``washout_alone/foreign`` from ``python -m jaxmca.validate --mca drl --policy P`` of
``python scripts/washout_alone.py policies/kr500_shaped.npz P``: the network's start, the washout on the policy's follower),
``reports/foreign/report.json`` (the nine foreign drives), ``reports/evaluation/supervisor_off.json``
(``python -m jaxmca.evaluate policies/kr500.npz --bank``) and ``reports/timing/timing.json``
(``python benchmarks/mca_timing.py --out reports/timing``). The tables sit between
``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` lines.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from jaxmca.reference.datasets import VALIDATION_NAMES

ROOT = pathlib.Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
MODEL_CARD = ROOT / "jaxmca" / "policies" / "kr500.md"
HEADLINE_MCAS = {"drl": "DRL (shipped policy)", "cw": "classical washout, tuned on J", "cw_felt": "classical washout, tuned on perception",
                 "nmpc": "NMPC, envelope, present reference only", "nmpc_free": "NMPC, no envelope, knows the future", "zero": "zero motion"}
FRONTIER_MCAS = {"nmpc_free": "free (joint limits only), full preview", "nmpc_full": "envelope, full preview, perceived cost",
                 "nmpc": "envelope, hold (the present reference held), perceived cost",
                 "nmpc_physical": "envelope, hold, physical cost", "nmpc_j": "envelope, hold, physical cost, weights tuned on J"}


def _read(relative: str):
    with open(ROOT / relative) as f:
        return json.load(f)


def _validation_rows(report: dict) -> list[dict]:
    return [row for row in report["rows"] if row["drive"].removesuffix(".csv") in VALIDATION_NAMES]


def headline_table() -> str:
    """J, perception score, amplitude, envelope exits and step time of every MCA of the validation report, and of
    the shipped shaped-washout policy (``reports/shaped``) after the shipped policy."""
    validation, foreign = _read("reports/validation/report.json"), _read("reports/foreign/report.json")
    shaped_validation, shaped_foreign = _read("reports/shaped/validation/report.json"), _read("reports/shaped/foreign/report.json")
    rows = _validation_rows(validation)
    prov, shaped_prov = validation["provenance"], shaped_validation["provenance"]
    lines = [f"On the {len(rows)} validation drives (means; exits over these, comma2k19 and the 9 foreign drives), "
             f"`python -m jaxmca.validate`, {prov['date']} (the shaped policy's row: {shaped_prov['date']}), {prov['machine']}:", "",
             "| MCA | J (lower is better) | perception score (0 perfect, 1 holding still) | perception score, 9 foreign drives "
             "| f_x / f_y amplitude | drives leaving the envelope | step time mean / p99 (ms) |",
             "|---|---|---|---|---|---|---|"]
    entries = [(mca, label, validation, foreign) for mca, label in HEADLINE_MCAS.items()]
    entries.insert(1, ("drl", SHAPED_MCAS["drl"], shaped_validation, shaped_foreign))
    for mca, label, report, foreign_report in entries:
        if mca not in report["mcas"]:
            continue
        scores = [row["mca"][mca] for row in _validation_rows(report)]
        J = np.mean([s["J"] for s in scores])
        perceived = np.mean([s["perceived_error"] for s in scores])
        amplitude = np.round(np.mean([s["amplitude"][:2] for s in scores], axis=0), 2) + 0.0  # no -0.00
        exits = report["summary"]["envelope_exit_drives"][mca] + foreign_report["summary"]["envelope_exit_drives"][mca]
        drives = len(report["rows"]) + len(foreign_report["rows"])
        timing = report["timing_ms"][mca]
        lines.append(f"| {label} | {J:.3f} | {perceived:.3f} | {foreign_report['summary']['mean_perceived_error'][mca]:.3f} "
                     f"| {amplitude[0]:.2f} / {amplitude[1]:.2f} | {exits} of {drives} | {timing['mean']:.3f} / {timing['p99']:.3f} |")
    return "\n".join(lines)


def frontier_table() -> str:
    """The NMPCs of the validation report: what knowing the future and keeping the envelope cost."""
    validation, foreign = _read("reports/validation/report.json"), _read("reports/foreign/report.json")
    rows = _validation_rows(validation)
    lines = ["| NMPC | J | perception score | perception score, 9 foreign drives | f_x / f_y amplitude | drives leaving the envelope "
             "| solve ms mean / p99 (worst drive) |", "|---|---|---|---|---|---|---|"]
    for mca, label in FRONTIER_MCAS.items():
        if mca not in validation["mcas"]:
            continue
        scores = [row["mca"][mca] for row in rows]
        solves = [row["mca"][mca]["solves"] for row in validation["rows"]]
        amplitude = np.round(np.mean([s["amplitude"][:2] for s in scores], axis=0), 2) + 0.0
        exits = validation["summary"]["envelope_exit_drives"][mca] + foreign["summary"]["envelope_exit_drives"].get(mca, 0)
        drives = len(validation["rows"]) + (len(foreign["rows"]) if mca in foreign["mcas"] else 0)
        lines.append(f"| {label} | {np.mean([s['J'] for s in scores]):.3f} | {np.mean([s['perceived_error'] for s in scores]):.3f} "
                     f"| {foreign['summary']['mean_perceived_error'][mca]:.3f} | {amplitude[0]:.2f} / {amplitude[1]:.2f} | {exits} of {drives} "
                     f"| {np.mean([v['ms_mean'] for v in solves]):.1f} / {max(v['ms_p99'] for v in solves):.1f} |")
    return "\n".join(lines)


PAPER_MS = {"DRL": 0.965, "CW": 0.300, "NMPC": 1546.5}
"""The paper's mean compute time per step (its own machine; ``mca_spec.md``)."""


def timing_table() -> str:
    """Compute time per step of every MCA, supervisor on, from one run of ``benchmarks/mca_timing.py``."""
    timing = _read("reports/timing/timing.json")
    lines = [f"`python benchmarks/mca_timing.py --out reports/timing`, {timing['date']}, {timing['machine']}, supervisor on, "
             f"{len(timing['drives'])} validation drives:", "",
             "| MCA | mean (ms) | median (ms) | p99 (ms) | max (ms) |", "|---|---|---|---|---|"]
    for row in timing["ms"].values():
        lines.append(f"| {row['label']} | {row['mean']:.3f} | {row['median']:.3f} | {row['p99']:.3f} | {row['max']:.2f} |")
    lines.append(f"| the paper's DRL, CW, NMPC (their machine, mean) | {PAPER_MS['DRL']} / {PAPER_MS['CW']} / {PAPER_MS['NMPC']} | | | |")
    return "\n".join(lines)


def model_card_table(reports: str = "reports") -> str:
    """A shipped policy on every set (supervisor off): J, perception score, amplitude, false cues, envelope; from
    ``reports``' ``evaluation/supervisor_off.json`` and ``foreign/report.json``."""
    evaluation = _read(f"{reports}/evaluation/supervisor_off.json")
    foreign = [dict(row["mca"]["drl"], drive=row["drive"]) for row in _read(f"{reports}/foreign/report.json")["rows"]]
    validation = [r for r in evaluation if r["drive"].removesuffix(".csv") in VALIDATION_NAMES]
    comma = [r for r in evaluation if r["drive"].startswith("drive_segment")]
    bank = [r for r in evaluation if r not in validation and r not in comma]
    lines = ["| set | drives | mean J | mean perception score (worst) | mean f_x / f_y amplitude | largest false cue "
             "(threshold units) | largest tilt (deg) | largest head excursion (m) | drives leaving the envelope |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, runs in (("validation", validation), ("comma2k19 (real)", comma), ("robustness bank", bank), ("foreign vehicle models", foreign)):
        perceived = [r["perceived_error"] for r in runs]
        amplitude = np.mean([r["amplitude"][:2] for r in runs], axis=0)
        lines.append(f"| {name} | {len(runs)} | {np.mean([r['J'] for r in runs]):.3f} | {np.mean(perceived):.3f} ({max(perceived):.3f}) "
                     f"| {amplitude[0]:.3f} / {amplitude[1]:.3f} | {max(max(r['false_cues']) for r in runs):.2f} "
                     f"| {max(r['tilt_max_deg'] for r in runs):.1f} | {max(r['head_excursion_max_m'] for r in runs):.2f} "
                     f"| {sum(r['envelope_exits'] > 0 for r in runs)} |")
    return "\n".join(lines)


def shaped_table() -> str:
    """The shipped shaped-washout policy against the washout it shapes and the envelope NMPC, on validation and
    the foreign drives (``reports/shaped``, and the NMPC's runs of the same drives in ``reports/validation`` and
    ``reports/foreign``); the Wilcoxon signed-rank test, two-sided, over the set's drives."""
    from scipy.stats import wilcoxon

    lines = ["| set | MCA | J | perception score (worst) | f_x / f_y amplitude | largest false cue | drives leaving the envelope "
             "| the DRL better than it on the perception score (Wilcoxon p) |", "|---|---|---|---|---|---|---|---|"]
    for name, folder, main_path in (("validation", "validation", "reports/validation/report.json"),
                                    ("9 foreign drives", "foreign", "reports/foreign/report.json")):
        shaped_path, alone_path = f"reports/shaped/{folder}/report.json", f"reports/shaped/washout_alone/{folder}/report.json"
        shaped, alone, main = _read(shaped_path), _read(alone_path), _read(main_path)
        pick = _validation_rows if name == "validation" else (lambda report: report["rows"])
        rows = {"drl": [row["mca"]["drl"] for row in pick(shaped)], "alone": [row["mca"]["drl"] for row in pick(alone)],
                "cw_felt": [row["mca"]["cw_felt"] for row in pick(shaped)], "nmpc": [row["mca"]["nmpc"] for row in pick(main)]}
        for other_path, other in ((alone_path, alone), (main_path, main)):
            if [row["drive"] for row in pick(shaped)] != [row["drive"] for row in pick(other)]:
                raise ValueError(f"{shaped_path} and {other_path}: not the same drives")
        drl = [s["perceived_error"] for s in rows["drl"]]
        for mca, scores in rows.items():
            perceived = [s["perceived_error"] for s in scores]
            amplitude = np.round(np.mean([s["amplitude"][:2] for s in scores], axis=0), 2) + 0.0
            test = "" if mca == "drl" else f"{sum(a < b for a, b in zip(drl, perceived))} of {len(drl)} ({wilcoxon(drl, perceived).pvalue:.2g})"
            lines.append(f"| {name} | {SHAPED_MCAS[mca]} | {np.mean([s['J'] for s in scores]):.3f} | {np.mean(perceived):.3f} ({max(perceived):.3f}) "
                         f"| {amplitude[0]:.2f} / {amplitude[1]:.2f} | {max(max(s['false_cues']) for s in scores):.2f} "
                         f"| {sum(s['envelope_exits'] > 0 for s in scores)} | {test} |")
    return "\n".join(lines)


SHAPED_MCAS = {"drl": "DRL shaping the perception-tuned washout (`policies/kr500_shaped.npz`)",
               "alone": "its start: the perception-tuned washout alone on the policy's weighted follower",
               "cw_felt": "the perception-tuned washout alone (the classical washout MCA)",
               "nmpc": "NMPC, envelope, present reference only"}
BASELINES = ROOT / "docs" / "baselines.md"
SHAPED_CARD = ROOT / "jaxmca" / "policies" / "kr500_shaped.md"
TABLES = [(README, "headline", headline_table), (README, "frontier", frontier_table), (README, "timing", timing_table),
          (README, "shaped", shaped_table), (BASELINES, "frontier", frontier_table),
          (MODEL_CARD, "sets", model_card_table), (SHAPED_CARD, "sets", lambda: model_card_table("reports/shaped"))]
"""Where each table goes: (file, marker name, what writes it)."""


def replaced(text: str, name: str, table: str, path) -> str:
    """``text`` with the block between ``name``'s markers replaced by ``table``; ValueError naming the
    file if the markers are missing."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    if text.count(start) != 1 or text.count(end) != 1 or text.index(start) > text.index(end):
        raise ValueError(f"{path}: expected one '{start}' line followed by one '{end}' line")
    head, rest = text.split(start)
    return head + start + "\n" + table + "\n" + end + rest.split(end, 1)[1]


def stale() -> list[str]:
    """The files whose tables disagree with the reports."""
    return sorted({str(path) for path, name, make in TABLES if replaced(path.read_text(), name, make(), path) != path.read_text()})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="write the tables into README.md and the model card")
    mode.add_argument("--check", action="store_true", help="exit 1 if a file disagrees with the reports")
    args = parser.parse_args(argv)
    if args.check:
        files = stale()
        for path in files:
            print(f"{path}: its table disagrees with the reports; run python scripts/report_tables.py --write", file=sys.stderr)
        return 1 if files else 0
    for path, name, make in TABLES:
        if args.write:
            path.write_text(replaced(path.read_text(), name, make(), path))
        else:
            print(make(), end="\n\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

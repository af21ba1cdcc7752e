"""The command-line tools, one line and one example each: what ``python -m jaxmca`` lists and what every
tool's ``--help`` ends with. Importing it imports no JAX."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Tool:
    """One tool: run as ``python -m <module>``; its ``main(argv)`` lives in ``main_module``."""

    module: str
    main_module: str
    summary: str
    example: str


TOOLS = (
    Tool("jaxmca.train", "jaxmca.train", "train a policy with Brax PPO (a preset, --set FIELD=VALUE), export it; --sweep runs the Optuna sweep",
         "python -m jaxmca.train --preset warm_start --out runs/warm_start"),
    Tool("jaxmca.evaluate", "jaxmca.validation.evaluate", "J and the perception score of a policy file per validation (and bank) drive",
         "python -m jaxmca.evaluate policies/kr500.npz --bank --out runs/evaluation"),
    Tool("jaxmca.validate", "jaxmca.validation.validate", "compare MCAs (DRL, washouts, NMPC, zero motion) on drives: report.md, report.json, PNGs",
         "python -m jaxmca.validate --mca drl,cw,cw_felt,zero --data ../shared/data/foreign --out runs/foreign"),
    Tool("jaxmca.serve", "jaxmca.serve.__main__", "serve the NumPy MCA over UDP, one joint command per reference packet",
         "python -m jaxmca.serve --policy policies/kr500.npz --listen 127.0.0.1:5005"),
    Tool("jaxmca.serve.replay", "jaxmca.serve.replay", "send a drive to an MCA server at its clock and record the replies",
         "python -m jaxmca.serve.replay drive.csv --to 127.0.0.1:5005 --out replies.csv"),
    Tool("jaxmca.deploy", "jaxmca.deploy.cli", "run a policy file in the real-time loop over a drive (NumPy only)",
         "python -m jaxmca.deploy policies/kr500.npz --lag-steps 2"),
    Tool("jaxmca.export", "jaxmca.export", "export a run's checkpoint to a policy file (.npz)",
         "python -m jaxmca.export runs/warm_start --out policy.npz"),
    Tool("jaxmca.reference", "jaxmca.reference.cli", "generate the reference datasets; check, resample and plot cue logs",
         "python -m jaxmca.reference check drive.csv"),
    Tool("jaxmca.demo", "jaxmca.demo", "drive the platform model alone through a scripted run (PNG, summary)",
         "python -m jaxmca.demo --out runs/demo"),
    Tool("jaxmca.baselines.tune_washout", "jaxmca.baselines.tune_washout", "tune the classical washout with SHGO on J or on the perception score",
         "python -m jaxmca.baselines.tune_washout --objective perceived --out runs/cw_felt.json"),
    Tool("jaxmca.baselines.tune_nmpc", "jaxmca.baselines.tune_nmpc", "tune the envelope NMPC's cost weights with Optuna on the perception score or on J",
         "python -m jaxmca.baselines.tune_nmpc --objective perceived --trials 40 --out runs/nmpc_felt.json"),
    Tool("jaxmca.warm_start", "jaxmca.warm_start", "tune the feedback washout, the warm start's teacher, on J or on the perception score",
         "python -m jaxmca.warm_start --objective perceived --method random --out runs/teacher.json"),
)
"""Every tool, in the order ``python -m jaxmca`` lists them."""


def epilog(module: str) -> str:
    """The last lines of ``module``'s ``--help``: its example."""
    tool = next(t for t in TOOLS if t.module == module)
    return f"example:\n  {tool.example}"


def listing() -> str:
    """What ``python -m jaxmca`` prints."""
    width = max(len(t.module) for t in TOOLS) + len("python -m ")
    lines = ["jaxmca: deep-reinforcement-learning motion cueing. The tools (each with --help):", ""]
    lines += [f"  {'python -m ' + t.module:<{width}}  {t.summary}" for t in TOOLS]
    return "\n".join(lines)

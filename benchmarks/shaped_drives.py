"""The command line shared by the benchmarks that run a shaped-washout policy file on drives named by hand
(``action_chatter.py``, ``jax_numpy_parting.py``, ``gate_share.py``): the file, the set, the drives, the washout alone."""

from __future__ import annotations


def add_arguments(parser) -> None:
    """The policy file, ``--data``, ``--drives`` and ``--washout-alone``."""
    parser.add_argument("policy", help="a shaped-washout policy file")
    parser.add_argument("--data", default="validation", help="'validation', 'bank' or a folder of CSV logs, as validate's --data")
    parser.add_argument("--drives", nargs="+", required=True, help="drive names of that set (without .csv)")
    parser.add_argument("--washout-alone", action="store_true", help="the file's network replaced by zero (shaped_mca.washout_alone): its start")


def policy_and_drives(parser, args):
    """(the policy file, its washout alone with ``--washout-alone``; {drive name: its log} of ``--data``, pre-processed
    as the file says); ``parser.error`` naming the file that is not a shaped-washout policy or the drives not in the set."""
    from jaxmca.deploy import policy_file
    from jaxmca.shaped_mca import washout_alone
    from jaxmca.validation.validate import load_drives

    policy = policy_file.read(args.policy)
    if policy.variant != "shaped":
        parser.error(f"{args.policy}: a {policy.variant} policy, not a shaped-washout one")
    if args.washout_alone:
        policy = washout_alone(policy)
    logs = {log.name.removesuffix(".csv"): log for log in load_drives([args.data], policy.preprocessing)}
    missing = [n for n in args.drives if n not in logs]
    if missing:
        parser.error(f"--drives: not in {args.data}: {', '.join(missing)}")
    return policy, logs

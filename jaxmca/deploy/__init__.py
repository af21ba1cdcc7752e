"""The deployed MCA, NumPy only (importing this package imports no JAX): the policy-file format
(``policy_file``), the MCA (``mca.NumpyMCA``; ``load_mca`` also loads a shaped-washout policy as
``shaped.ShapedWashoutMCA``), the loop through a drive (``loop.run_loop``) and its CLI (``python -m jaxmca.deploy``)."""

from jaxmca.deploy.loop import LoopReport, run_loop
from jaxmca.deploy.mca import Command, NumpyMCA, load_mca
from jaxmca.deploy.policy_file import Policy, PolicyFileError
from jaxmca.deploy.supervisor import Supervisor, SupervisorConfig

__all__ = ["Command", "LoopReport", "NumpyMCA", "Policy", "PolicyFileError", "Supervisor", "SupervisorConfig", "load_mca", "run_loop"]

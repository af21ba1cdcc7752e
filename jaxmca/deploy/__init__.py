"""The deployed MCA, NumPy only (importing this package imports no JAX): the policy-file format
(``policy_file``), the MCA (``mca.NumpyMCA``; ``jaxmca.shaped_mca.load_mca`` loads any policy file, a
shaped-washout one as ``ShapedWashoutMCA``), the loop through a drive (``loop.run_loop``) and its CLI (``python -m jaxmca.deploy``)."""

from jaxmca.deploy.loop import LoopReport, run_loop
from jaxmca.deploy.mca import Command, NumpyMCA
from jaxmca.deploy.policy_file import Policy, PolicyFileError
from jaxmca.deploy.supervisor import Supervisor, SupervisorConfig

__all__ = ["Command", "LoopReport", "NumpyMCA", "Policy", "PolicyFileError", "Supervisor", "SupervisorConfig", "run_loop"]

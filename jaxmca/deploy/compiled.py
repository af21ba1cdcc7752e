"""The compiled MCA step: ``online.step`` as C, built with the system's C compiler, called through ctypes.

Why generated C: the step is about 700 small array operations; NumPy pays a microsecond or more of
dispatch for each, C pays nanoseconds. The C is not written by hand: ``generate`` (at export, where JAX is
at hand) traces the very array code NumPy runs (``jaxmca.codegen``), so there is one source of the
physics. The policy file carries the source (``compiled/source``); loading compiles it once per machine
with ``cc -O3 -march=native`` (``FLAGS``) into a cache (``$JAXMCA_CACHE``, default ``~/.cache/jaxmca``) and loads the
library. Nothing here imports JAX; a missing compiler or a failed build raises ``CompiledStepError``, and
``NumpyMCA`` then warns and runs the NumPy step (``JAXMCA_REQUIRE_COMPILED=1`` makes a policy's compiled step
that cannot be built or loaded an error: CI sets it).

The source defines ``void jaxmca_step(const double *const *in, double *const *out)`` with in = (carry
(``online.FLAT_SIZE``), references (6: f then omega), action (6), flags (2: the supervisor on, the given
action taken instead of the policy's), obs_mean (42), obs_std (42), then each layer's kernel and bias),
out = (carry, command_limited (1)); the carry is updated in place. Its supervisor has the settings in
``compiled/settings`` (the defaults); only the branch taken runs (the policy or the given action, the
supervisor's own step or not).
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import json
import os
import platform as pyplatform
import shutil
import subprocess
import tempfile

import numpy as np

from jaxmca.deploy import online

FUNCTION = "jaxmca_step"
FLAGS = ("-O3", "-march=native", "-mprefer-vector-width=256", "-ffp-contract=off", "-fPIC", "-shared")
"""``-mprefer-vector-width=256``: gcc 12.2 at ``-O3 -march=native`` with 512-bit vectors miscompiles a gather
of the generated code (the Tustin coefficients of a first-order filter, ``tests/test_compiled_step.py``)."""
REQUIRE_ENV = "JAXMCA_REQUIRE_COMPILED"
CACHE_ENV = "JAXMCA_CACHE"


class CompiledStepError(RuntimeError):
    """The compiled step cannot be built or loaded here (the message says why)."""


class CompiledStepMismatch(CompiledStepError):
    """A compiled step generated for another robot, platform, network or supervisor."""


def supervisor_settings(supervisor) -> dict:
    """What of a ``Supervisor`` the generated code bakes in: its settings and the cockpit envelope (as JSON
    reads them back)."""
    return json.loads(json.dumps({"settings": supervisor.settings.to_dict(), "cockpit": supervisor.cockpit.to_dict()}))


def _robot_record(robot) -> dict:
    return {f.name: np.asarray(getattr(robot, f.name)).tolist() if f.name != "limits" else
            {g.name: np.asarray(getattr(robot.limits, g.name)).tolist() for g in dataclasses.fields(robot.limits)}
            for f in dataclasses.fields(robot)}


def digest(record: dict) -> str:
    """A hash of a JSON-able record (what a generated source bakes in)."""
    return hashlib.sha256(json.dumps(record, sort_keys=True, default=str).encode()).hexdigest()


def model_record(robot, platform_config) -> dict:
    """What of the platform every generated step bakes in: the robot and the platform settings."""
    return {"robot": _robot_record(robot), "platform": platform_config.to_dict()}


def fingerprint(policy) -> str:
    """A hash of what of ``policy`` the generated code bakes in: the robot, the platform settings and the
    network's structure (activation, output, layer shapes, mirror signs, a residual's base)."""
    return digest(model_record(policy.robot, policy.platform) | {
        "activation": policy.activation, "output": policy.output, "layers": [[list(np.shape(k)), list(np.shape(b))] for k, b in policy.layers],
        "mirror": None if policy.mirror is None else [np.asarray(s).tolist() for s in policy.mirror],
        "base": None if policy.base is None else policy.base.to_dict()})


def generate(policy) -> tuple[str, dict]:
    """(C source, what it bakes in: ``Policy.compiled_settings``) of ``policy``'s step (build time: needs JAX). The robot,
    the platform settings and the supervisor's are written into the code; the weights and the normaliser
    are arguments."""
    import jax.numpy as jnp

    from jaxmca import codegen, platform
    from jaxmca.deploy.supervisor import Supervisor

    supervisor = Supervisor(policy.robot, policy.platform)
    head_origin_m = platform.initial_state(policy.robot, policy.platform).head_pos_m
    weights = [array for layer in policy.layers for array in layer]
    carry = online.pack(_rest_carry(policy))

    def step(flat, refs, action, flags, obs_mean, obs_std, *layers):
        p = dataclasses.replace(policy, layers=list(zip(layers[::2], layers[1::2])), obs_mean=obs_mean, obs_std=obs_std)
        following, limited = online.step(p, supervisor, head_origin_m, online.unpack(flat, jnp), refs[:3], refs[3:], jnp,
                                         action=action, action_given=flags[1] > 0.5, supervisor_on=flags[0] > 0.5)
        return online.pack(following, jnp), jnp.reshape(limited.astype(jnp.float64), (1,))

    source = codegen.c_source(step, [carry, np.zeros(6), np.zeros(6), np.zeros(2), policy.obs_mean, policy.obs_std, *weights], FUNCTION)
    return source, supervisor_settings(supervisor) | {"fingerprint": fingerprint(policy)}


def _rest_carry(policy) -> online.Carry:
    from jaxmca import cueing, platform

    state = platform.initial_state(policy.robot, policy.platform)
    return online.Carry(state, cueing.rest_output(policy.robot, state), state.q_rad, np.zeros(6), np.bool_(False))


def cache_dir() -> str:
    return os.environ.get(CACHE_ENV) or os.path.join(os.path.expanduser("~"), ".cache", "jaxmca")


def build(source: str) -> str:
    """The path of the shared library of ``source``, compiled into the cache if not there yet (atomically:
    concurrent loaders never see half a library)."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise CompiledStepError("no C compiler (cc or gcc) on the PATH")
    key = hashlib.sha256("\0".join([source, compiler, *FLAGS, pyplatform.machine(), _cpu_model()]).encode()).hexdigest()[:20]
    directory = cache_dir()
    library = os.path.join(directory, f"jaxmca_step_{key}.so")
    if os.path.exists(library):
        return library
    try:
        os.makedirs(directory, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=directory) as tmp:
            c_file, so_file = os.path.join(tmp, "step.c"), os.path.join(tmp, "step.so")
            with open(c_file, "w") as f:
                f.write(source)
            done = subprocess.run([compiler, *FLAGS, "-o", so_file, c_file, "-lm"], capture_output=True, text=True, timeout=300)
            if done.returncode != 0:
                raise CompiledStepError(f"{compiler} failed on the generated step: {done.stderr.strip()[-2000:]}")
            os.replace(so_file, library)
    except OSError as e:
        raise CompiledStepError(f"cannot build the compiled step in {directory}: {e}") from None
    return library


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next((line for line in f if line.startswith("model name")), "")
    except OSError:
        return ""


class CFunction:
    """A generated C function (``jaxmca.codegen``) built from its source and loaded: ``__call__()`` runs it from
    ``inputs`` into ``outputs`` (contiguous float64 arrays, held here; fill the inputs in place)."""

    def __init__(self, source: str, name: str, inputs: list, outputs: list):
        try:
            function = getattr(ctypes.CDLL(build(source)), name)
        except (OSError, AttributeError) as e:
            raise CompiledStepError(f"cannot load the compiled step: {e}") from None
        self.inputs, self.outputs = inputs, outputs
        in_array, out_array = ctypes.c_void_p * len(inputs), ctypes.c_void_p * len(outputs)
        function.argtypes, function.restype = [in_array, out_array], None
        self._args = (in_array(*[a.ctypes.data for a in inputs]), out_array(*[a.ctypes.data for a in outputs]))
        self._function = function

    def __call__(self) -> None:
        self._function(*self._args)


class CompiledStep:
    """The compiled step of one policy with its buffers: ``carry`` (``online.FLAT_SIZE``,), ``refs`` (6,)
    and ``action`` (6,) are filled by the caller, ``__call__(supervised, given_action)`` advances ``carry``
    and sets ``limited``."""

    def __init__(self, policy):
        if policy.compiled_source is None:
            raise CompiledStepError("the policy carries no compiled step (export it with this jaxmca to add one)")
        if (policy.compiled_settings or {}).get("fingerprint") != fingerprint(policy):
            raise CompiledStepMismatch("the policy's compiled step was generated for another robot, platform or network")
        self.supervisor_settings = {k: policy.compiled_settings[k] for k in ("settings", "cockpit")}
        self.carry, self.refs, self.action, self.limited = np.zeros(online.FLAT_SIZE), np.zeros(6), np.zeros(6), np.zeros(1)
        self._flags = np.zeros(2)
        weights = [np.ascontiguousarray(a, dtype=np.float64) for a in (policy.obs_mean, policy.obs_std, *[x for layer in policy.layers for x in layer])]
        self._function = CFunction(policy.compiled_source, FUNCTION, [self.carry, self.refs, self.action, self._flags, *weights],
                                   [self.carry, self.limited])

    def supports(self, supervisor) -> bool:
        """Whether the compiled code has this supervisor (None, or the settings it was generated with)."""
        return supervisor is None or supervisor_settings(supervisor) == self.supervisor_settings

    def __call__(self, supervised: bool, given_action: bool = False) -> None:
        self._flags[0], self._flags[1] = supervised, given_action
        self._function()


def required() -> bool:
    """Whether a fallback to the NumPy step is an error here (``JAXMCA_REQUIRE_COMPILED=1``)."""
    return os.environ.get(REQUIRE_ENV, "") not in ("", "0")


"""PyBullet's C API, callable from compiled (numba) code, on the clients of the ``pybullet``
module.

The Python API of PyBullet turns every call into a command to its physics server and every
answer into Python tuples: a step of a trial that reads 15 joint states and two feet, applies
two foot wrenches and 15 torques and steps the world costs about 30 µs of such calls around
an engine step of about 11 µs. PyBullet's module exports the C API that its Python functions
are written on (``b3RequestActualStateCommandInit``, ``b3GetLinkState``,
``b3JointControlSetDesiredForceTorque``, ``b3InitStepSimulationCommand``, …). Compiled code
that calls those functions directly issues the same commands with the same numbers, so the
engine computes exactly what it computes for the Python API — without the tuples.

Two things are needed:

* **The functions.** Each one used here is declared once below as a numba
  :class:`~numba.types.ExternalFunction` (pointers are passed as 64-bit integers, which the
  x86-64 and AArch64 calling conventions pass exactly like pointers) and its address, taken
  from the already loaded module with :mod:`ctypes`, is registered under its name with
  llvmlite. Compiled code then refers to the functions by name, so it can be cached on disk
  (``cache=True``) and linked again in a new process.
* **The client.** ``pybullet.connect`` keeps its clients in a module-private table,
  ``sPhysicsClients1`` (an array of ``b3PhysicsClientHandle``, indexed by the
  ``physicsClientId``). The module's ELF symbol table names it; its address is the module's
  load address plus the symbol's offset. :func:`client_handle` reads the handle and checks it
  against the Python API (same number of bodies, same joint count) before anyone uses it.
  When the symbol is missing (a stripped build) or the check fails, :func:`client_handle`
  raises :class:`CapiUnavailable` and the simulator falls back to its Python loop.

Status codes of the server (``CMD_ACTUAL_STATE_UPDATE_COMPLETED``, …) differ between PyBullet
versions, so they are not hard-coded: :func:`status_codes` measures them once per client
with ctypes calls.
"""

from __future__ import annotations

import ctypes
import os
import struct

import pybullet
from llvmlite import binding as _llvm
from numba import types

from comanwalk.errors import CapiUnavailable

LIBRARY_PATH = pybullet.__file__

_I64, _I32, _F64, _VOID = types.int64, types.int32, types.float64, types.void

#: name → numba signature (pointers and handles as int64).
_SIGNATURES = {
    "b3CanSubmitCommand": _I32(_I64),
    "b3GetNumBodies": _I32(_I64),
    "b3GetNumJoints": _I32(_I64, _I32),
    "b3SubmitClientCommandAndWaitStatus": _I64(_I64, _I64),
    "b3GetStatusType": _I32(_I64),
    "b3RequestActualStateCommandInit": _I64(_I64, _I32),
    "b3RequestActualStateCommandComputeLinkVelocity": _I32(_I64, _I32),
    "b3RequestActualStateCommandComputeForwardKinematics": _I32(_I64, _I32),
    "b3GetStatusActualState": _I32(_I64, _I64, _I64, _I64, _I64, _I64, _I64, _I64),
    "b3GetJointState": _I32(_I64, _I64, _I32, _I64),
    "b3GetLinkState": _I32(_I64, _I64, _I32, _I64),
    "b3ApplyExternalForceCommandInit": _I64(_I64),
    "b3ApplyExternalForce": _VOID(_I64, _I32, _I32, _I64, _I64, _I32),
    "b3ApplyExternalTorque": _VOID(_I64, _I32, _I32, _I64, _I32),
    "b3JointControlCommandInit2": _I64(_I64, _I32, _I32),
    "b3JointControlSetDesiredForceTorque": _I32(_I64, _I32, _F64),
    "b3InitStepSimulationCommand": _I64(_I64),
    "b3MultiplyTransforms": _VOID(_I64, _I64, _I64, _I64, _I64, _I64),
}

#: PyBullet's enums that are part of its public C API and stable across versions
#: (``SharedMemoryPublic.h``): ``CONTROL_MODE_TORQUE`` and ``EF_WORLD_FRAME``.
CONTROL_MODE_TORQUE = 1
EF_WORLD_FRAME = 2
#: ``struct b3LinkState`` is 33 doubles in PyBullet 3.2 (CoM pose, local inertial frame, link
#: frame, velocities, AABB); buffers are sized generously in case a version adds fields.
LINK_STATE_DOUBLES = 64
#: ``struct b3JointSensorState``: position, velocity, 6 reaction terms, motor torque.
JOINT_STATE_DOUBLES = 16
#: Offsets into ``struct b3LinkState`` [doubles].
LS_COM_POS, LS_LINK_POS, LS_LINK_ORN, LS_LIN_VEL, LS_ANG_VEL = 0, 14, 17, 21, 24


_lib = ctypes.CDLL(LIBRARY_PATH)  # the module Python already loaded (same handle)


def _address(name: str) -> int:
    return ctypes.cast(getattr(_lib, name), ctypes.c_void_p).value


for _name in _SIGNATURES:
    _llvm.add_symbol(_name, _address(_name))

# Compiled code calls these by name.
can_submit = types.ExternalFunction("b3CanSubmitCommand", _SIGNATURES["b3CanSubmitCommand"])
submit = types.ExternalFunction(
    "b3SubmitClientCommandAndWaitStatus", _SIGNATURES["b3SubmitClientCommandAndWaitStatus"]
)
status_type = types.ExternalFunction("b3GetStatusType", _SIGNATURES["b3GetStatusType"])
request_state = types.ExternalFunction(
    "b3RequestActualStateCommandInit", _SIGNATURES["b3RequestActualStateCommandInit"]
)
request_link_velocity = types.ExternalFunction(
    "b3RequestActualStateCommandComputeLinkVelocity",
    _SIGNATURES["b3RequestActualStateCommandComputeLinkVelocity"],
)
request_forward_kinematics = types.ExternalFunction(
    "b3RequestActualStateCommandComputeForwardKinematics",
    _SIGNATURES["b3RequestActualStateCommandComputeForwardKinematics"],
)
status_actual_state = types.ExternalFunction(
    "b3GetStatusActualState", _SIGNATURES["b3GetStatusActualState"]
)
joint_state = types.ExternalFunction("b3GetJointState", _SIGNATURES["b3GetJointState"])
link_state = types.ExternalFunction("b3GetLinkState", _SIGNATURES["b3GetLinkState"])
external_force_command = types.ExternalFunction(
    "b3ApplyExternalForceCommandInit", _SIGNATURES["b3ApplyExternalForceCommandInit"]
)
external_force = types.ExternalFunction("b3ApplyExternalForce", _SIGNATURES["b3ApplyExternalForce"])
external_torque = types.ExternalFunction(
    "b3ApplyExternalTorque", _SIGNATURES["b3ApplyExternalTorque"]
)
joint_control_command = types.ExternalFunction(
    "b3JointControlCommandInit2", _SIGNATURES["b3JointControlCommandInit2"]
)
set_joint_torque = types.ExternalFunction(
    "b3JointControlSetDesiredForceTorque", _SIGNATURES["b3JointControlSetDesiredForceTorque"]
)
step_command = types.ExternalFunction(
    "b3InitStepSimulationCommand", _SIGNATURES["b3InitStepSimulationCommand"]
)
multiply_transforms = types.ExternalFunction(
    "b3MultiplyTransforms", _SIGNATURES["b3MultiplyTransforms"]
)


# -- the client table ---------------------------------------------------------------------
def _elf_symbols(path: str, wanted: set[str]) -> dict[str, int]:
    """``st_value`` of the named symbols in an ELF64 little-endian file's ``.symtab`` and
    ``.dynsym`` sections (empty where absent)."""
    found: dict[str, int] = {}
    with open(path, "rb") as f:
        ident = f.read(16)
        if ident[:4] != b"\x7fELF" or ident[4] != 2 or ident[5] != 1:
            return found
        f.seek(0x28)
        (shoff,) = struct.unpack("<Q", f.read(8))
        f.seek(0x3A)
        shentsize, shnum, _ = struct.unpack("<HHH", f.read(6))
        f.seek(shoff)
        raw = f.read(shentsize * shnum)
        sections = [struct.unpack_from("<IIQQQQIIQQ", raw, i * shentsize) for i in range(shnum)]
        for sh in sections:
            sh_type, offset, size, link, entsize = sh[1], sh[4], sh[5], sh[6], sh[9]
            if sh_type not in (2, 11) or entsize != 24:  # SHT_SYMTAB, SHT_DYNSYM
                continue
            str_off, str_size = sections[link][4], sections[link][5]
            f.seek(str_off)
            names = f.read(str_size)
            f.seek(offset)
            table = f.read(size)
            for i in range(size // 24):
                st_name, _, _, _, st_value, _ = struct.unpack_from("<IBBHQQ", table, i * 24)
                end = names.find(b"\0", st_name)
                name = names[st_name:end].decode("ascii", "replace")
                if name in wanted and name not in found:
                    found[name] = st_value
    return found


_TABLE: int | None = None


def _client_table() -> int:
    """Run-time address of ``sPhysicsClients1`` (see the module docstring)."""
    global _TABLE
    if _TABLE is None:
        anchor = "b3GetStatusActualState"
        syms = _elf_symbols(os.path.realpath(LIBRARY_PATH), {anchor, "sPhysicsClients1"})
        if "sPhysicsClients1" not in syms or anchor not in syms:
            raise CapiUnavailable(
                "this PyBullet build has no symbol table entry for its client table "
                "(sPhysicsClients1)"
            )
        base = _address(anchor) - syms[anchor]
        _TABLE = base + syms["sPhysicsClients1"]
    return _TABLE


def client_handle(client_id: int, body: int) -> int:
    """The ``b3PhysicsClientHandle`` of ``pybullet`` client ``client_id`` [address], checked
    against the Python API on ``body``.

    Raises:
        CapiUnavailable: the handle cannot be found or does not match the client.
    """
    if not 0 <= client_id < 1024:  # MAX_PHYSICS_CLIENTS is 1024 in PyBullet 3.2
        raise CapiUnavailable(f"client id {client_id} out of range")
    handle = ctypes.c_void_p.from_address(_client_table() + 8 * client_id).value or 0
    if not handle or not _lib.b3CanSubmitCommand(ctypes.c_void_p(handle)):
        raise CapiUnavailable(f"no C client behind pybullet client {client_id}")
    n_bodies = _lib.b3GetNumBodies(ctypes.c_void_p(handle))
    n_joints = _lib.b3GetNumJoints(ctypes.c_void_p(handle), ctypes.c_int(body))
    if n_bodies != pybullet.getNumBodies(physicsClientId=client_id) or n_joints != (
        pybullet.getNumJoints(body, physicsClientId=client_id)
    ):
        raise CapiUnavailable(f"the C client does not match pybullet client {client_id}")
    return handle


def status_codes(handle: int, body: int) -> tuple[int, int]:
    """(status of a completed actual-state request, status of a completed step) as this
    PyBullet build numbers them. Steps the world once: call it on a world about to be
    rebuilt, never in the middle of a trial."""
    h = ctypes.c_void_p(handle)
    _lib.b3RequestActualStateCommandInit.restype = ctypes.c_void_p
    _lib.b3SubmitClientCommandAndWaitStatus.restype = ctypes.c_void_p
    _lib.b3InitStepSimulationCommand.restype = ctypes.c_void_p
    cmd = _lib.b3RequestActualStateCommandInit(h, ctypes.c_int(body))
    st = _lib.b3SubmitClientCommandAndWaitStatus(h, ctypes.c_void_p(cmd))
    state_ok = _lib.b3GetStatusType(ctypes.c_void_p(st))
    cmd = _lib.b3InitStepSimulationCommand(h)
    st = _lib.b3SubmitClientCommandAndWaitStatus(h, ctypes.c_void_p(cmd))
    step_ok = _lib.b3GetStatusType(ctypes.c_void_p(st))
    return int(state_ok), int(step_ok)

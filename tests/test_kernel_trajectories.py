"""The compiled kernel reproduces its recorded trajectories bit for bit.

``tests/data/kernel_trajectories.npz`` holds the kernel's outputs on three fixed command sequences
(written by ``tests/data/make_kernel_trajectories.py``): a run-up and reversal on 0.7 m tubes, a
throttled move with a brake stop on 5 m tubes, and the same with every kernel effect of the library on.
A refactoring of the kernel (its stages, its parameter slots, the effects' terms) must leave them
unchanged; a change of the physics regenerates the file on purpose.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from benchctl.sim import model as _m

DATA = Path(__file__).parent / "data"


def _maker():
    spec = importlib.util.spec_from_file_location("make_kernel_trajectories", DATA / "make_kernel_trajectories.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MAKER = _maker()
RECORDED = np.load(DATA / "kernel_trajectories.npz")


@pytest.mark.parametrize("name", list(MAKER.cases()))
def test_the_kernel_reproduces_its_recorded_trajectories_bit_for_bit(name):
    out = MAKER.run(*MAKER.cases()[name])
    assert np.ptp(out["phi_true"]) > np.radians(90), "the sequence must move the shaft"
    for k, v in out.items():
        ref = RECORDED[f"{name}/{k}"]
        assert v.shape == ref.shape, k
        assert np.array_equal(v, ref), (k, float(np.max(np.abs(v - ref))))


def test_every_parameter_slot_has_a_name_that_can_be_found():
    """Each entry of the parameter vector is a module constant ``P_<NAME>`` equal to its index: in
    ``benchctl.sim.model`` for the thesis model's slots, in the effect's own module for an effect's."""
    import importlib

    from benchctl.sim import effects as fx

    owner = {slot: importlib.import_module(cls.__module__) for cls in fx.EFFECTS.values() for slot in cls.slots}
    for i, n in enumerate(_m._PNAMES):
        mod = owner.get(n, _m)
        assert getattr(mod, "P_" + n.upper()) == i == _m.PIDX[n], n
    assert len(_m._PNAMES) == _m.N_PARAM == len(set(_m._PNAMES))

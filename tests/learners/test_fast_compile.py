"""The compiled simulator says so before a compile numba's cache cannot spare, and only then."""

from __future__ import annotations

import io

from asrn.learners.fast import COMPILE_SECONDS, _kernel, announce_compile, simulate
from asrn.learners.tabular import TabularConfig


class _Uncompiled:
    """A stand-in for a numba dispatcher that is neither loaded nor cached."""

    __name__ = "_kernel_2_on"
    overloads: dict = {}

    def py_func(self):  # pragma: no cover - never called
        pass


def test_the_message_comes_before_a_compile_and_not_after():
    out = io.StringIO()
    assert announce_compile(_Uncompiled(), out)
    text = out.getvalue()
    assert text.startswith("compiling the simulator once (~") and text.rstrip().endswith(" s)")
    assert any(f"~{s} s" in text for s in COMPILE_SECONDS.values())
    # Once a kernel is loaded in the process there is nothing to say for it.
    from asrn.envs.bandit import BanditArms

    simulate(TabularConfig(), BanditArms(0.0, 0.0, 1.0, 10.0), 2, 20)
    loaded = _kernel.KERNELS[(False, True, False, False)]
    assert loaded.overloads
    out = io.StringIO()
    assert not announce_compile(loaded, out) and out.getvalue() == ""


def test_each_kind_of_run_has_its_own_kernel():
    assert len(set(map(id, _kernel.KERNELS.values()))) == len(_kernel.KERNELS) == 12
    assert _kernel.kernel_for(False, True, False) is _kernel.KERNELS[(False, True, False, False)]
    # Full records compile with the scheme either way.
    assert _kernel.kernel_for(True, True, False) is _kernel.KERNELS[(True, True, True, False)]
    assert _kernel.kernel_for(False, False, True, True) is _kernel.KERNELS[(False, False, True, True)]

"""What every velocity loop provides: its flat constants for the compiled kernel."""

from __future__ import annotations

import abc

from ..model.plant import Plant


class VelocityLoop(abc.ABC):
    """A law that makes ``(v, ω)`` follow the kinematic commands ``(v_c, ω_c)``."""

    name: str

    @abc.abstractmethod
    def kernel_params(self, nominal: Plant) -> dict[str, float]:
        """Its entries of :class:`ddmr.control.tracking.ControllerConsts`.

        ``nominal`` is the plant the controller believes in (never told of a payload).
        """

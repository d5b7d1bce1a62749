"""The shake: a sinusoid of the given amplitude at ``shake_frequency_hz`` for the window
(a hand moving back and forth; docs/protocol.md, "Profiles")."""

from __future__ import annotations

import math

from harness.sim.profiles.profile import Profile


class Shake(Profile):
    name = "shake"

    def load(self, c, dt, magnitude, done, k, n_rise):
        # a staircase of profile_update_steps: the value at the chunk's midpoint
        return k, magnitude * math.sin(2 * math.pi * c.disturbance.shake_frequency_hz
                                       * (done + 0.5 * k) * dt)

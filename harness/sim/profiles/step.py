"""The step: the load rises to its magnitude (instantly, or along a smoothstep at
``step_rise_rate``) and holds for the whole window (the v1 protocol; docs/protocol.md)."""

from __future__ import annotations

from harness.sim.profiles.profile import Profile


class Step(Profile):
    name = "step"
    early_exit = True

    def schedule(self, c, dt, magnitude, rise_rate):
        n, _ = super().schedule(c, dt, magnitude, rise_rate)
        # The full magnitude is held for the whole window after the rise. Smoothstep
        # 3x^2 - 2x^3 over 1.5 m / rate: its peak rate is the rise rate and its rate is
        # continuous at the end (no ringing from a kink); an infinite rate: no rise.
        n_rise = int(round(1.5 * magnitude / rise_rate / dt))
        return n + n_rise, n_rise

    def chunk_steps(self, c):
        return c.checks.check_every_steps  # a constant load: only the checks split the window

    def initial_load(self, magnitude, n_rise):
        return magnitude if n_rise == 0 else None

    def load(self, c, dt, magnitude, done, k, n_rise):
        if done < n_rise:
            # the rise: a staircase of profile_update_steps (the value at the chunk's
            # midpoint), then constant
            k = min(c.trial.profile_update_steps, n_rise - done)
            x = min(1.0, (done + 0.5 * k) / n_rise)
            return k, magnitude * x * x * (3.0 - 2.0 * x)
        return k, magnitude

"""Disturbance profiles: the registry ``PROFILES`` (name -> profile), filled here in the
order the CLI, the config's errors and the docs list them (the protocol a profile follows:
harness.sim.profiles.profile)."""

from harness.sim.profiles.profile import PROFILES, Profile, get_profile, register_profile
from harness.sim.profiles.ramp import Ramp
from harness.sim.profiles.sine import Shake
from harness.sim.profiles.step import Step

for _cls in (Step, Ramp, Shake):
    register_profile(_cls)

__all__ = ["PROFILES", "Profile", "get_profile", "register_profile"]

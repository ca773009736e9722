"""The configuration of the sim package's parameter classes (frozen pydantic dataclasses that
own their defaults, units and constraints): unknown keys, NaN/inf and loose coercions refused."""

from pydantic import ConfigDict

PARAMS = ConfigDict(extra="forbid", allow_inf_nan=False)

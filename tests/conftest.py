"""Fixtures every test module can use."""

from emulator_fixture import emulator  # noqa: F401  (the PLC emulator fixture)

"""The vision tests' end-to-end part uses the e2e suite's emulator fixture."""

from tests.e2e.conftest import fast_emulator  # noqa: F401

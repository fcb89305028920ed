"""Scripts behind make targets (sys-deps, test-stress) and their tests."""

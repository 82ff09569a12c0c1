"""The control laws: pure, unit-tested, no I/O (state in, rotor speeds out)."""

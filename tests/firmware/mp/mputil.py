# Helpers for the MicroPython-side cases: a config copy with overrides, and fast-forwarding the loop.
import config


class Cfg:
    pass


def make_cfg(**overrides):
    c = Cfg()
    for name in dir(config):
        if name[0] != "_" and name.upper() == name:
            setattr(c, name, getattr(config, name))
    for name, value in overrides.items():
        if not hasattr(c, name):
            raise AttributeError(f"config has no {name}")
        setattr(c, name, value)
    return c


def expect_equal(got, want, what):
    if got != want:
        raise AssertionError(f"{what}: got {got!r}, want {want!r}")

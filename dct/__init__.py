"""dct: MARL platoon control over imperfect V2V radio."""

from dct.core.version import __version__


def __getattr__(name: str):
    # dct.make_env without importing torch, numpy and PettingZoo on every `import dct`
    if name == "make_env":
        from dct.interop.pettingzoo import make_env

        return make_env
    raise AttributeError(f"module 'dct' has no attribute {name!r}")


__all__ = ["__version__", "make_env"]

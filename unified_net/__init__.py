"""unified-net: one ResNet encoder + pyramid decoder with pluggable heads for RoboCup perception.

`unified_net.load(...)` -> a `Network` for use from Python (see unified_net.api). Importing the
package stays cheap: the API, and torch with it, is imported on the first use of those names.
"""

__version__ = "0.1.0"

_API = ("load", "Network")


def __getattr__(name: str):
    if name in _API:
        from unified_net import api

        return getattr(api, name)
    raise AttributeError(f"module 'unified_net' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])

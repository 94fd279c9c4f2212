"""Import Open3D once, quietly, with an actionable message where its system library is missing."""
from __future__ import annotations

try:
    import open3d as o3d
except ImportError as exc:  # pragma: no cover - depends on the machine
    hint = ""
    if "libusb" in str(exc):
        hint = (" Open3D needs the system library libusb-1.0: on Debian/Ubuntu run "
                "'apt-get install libusb-1.0-0' (or 'make setup', which does it).")
    raise ImportError(f"cannot import open3d: {exc}.{hint}") from exc

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

__all__ = ["o3d"]
